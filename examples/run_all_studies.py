"""Run every study of neuromech.studies (figures + summary.json per study, an index on top).

    python examples/run_all_studies.py [out_dir] [study ...]      # default ./out, all studies
"""
import json
import sys

from neuromech.studies import STUDY_NAMES, run_all

out = sys.argv[1] if len(sys.argv) > 1 else "out"
names = tuple(sys.argv[2:]) or STUDY_NAMES
index = run_all(out, names)
for name, entry in index["studies"].items():
    print(f"{name:13s} {entry['wall_time_s']:6.1f} s")
    for finding, holds in entry.get("paper_findings", {}).items():
        print(f"    {'yes' if holds else 'NO ':3s}  {finding}")
print(json.dumps({"total_wall_time_s": index["total_wall_time_s"]}))
