"""``python -m vril evaluate ...`` (see ``vril.evaluation``) and ``python -m vril
export-lerobot ...`` (see ``vril.lerobot``)."""

import sys

USAGE = """usage: python -m vril evaluate MODULE:CALLABLE --task TASK [--episodes N] [--split S] [--seed S] [--report FILE]
       python -m vril export-lerobot DATASET OUT [--repo-id NAME] [--with-failures]"""

if __name__ == "__main__":
    command = sys.argv[1] if len(sys.argv) > 1 else ""
    if command == "evaluate":
        from vril import evaluation

        sys.exit(evaluation.main(sys.argv[2:]))
    if command == "export-lerobot":
        from vril import lerobot

        sys.exit(lerobot.main(sys.argv[2:]))
    print(USAGE, file=sys.stderr)
    sys.exit(2)
