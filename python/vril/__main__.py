"""``python -m vril evaluate MODULE:CALLABLE --task TASK ...``: see ``vril.evaluation``."""

import sys

from vril import evaluation

if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] != "evaluate":
        print("usage: python -m vril evaluate MODULE:CALLABLE --task TASK [--episodes N] "
              "[--split train|test] [--seed S] [--report FILE]", file=sys.stderr)
        sys.exit(2)
    sys.exit(evaluation.main(sys.argv[2:]))
