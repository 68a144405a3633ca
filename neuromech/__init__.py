"""neuromech"""
