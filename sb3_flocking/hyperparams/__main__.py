"""``python -m sb3_flocking.hyperparams``: write ``ddpg.yml`` from the settings (a tool of a
source checkout: an installed package's copy is pip's, and is left alone)."""

import argparse
import sys

from sb3_flocking.atomic import atomic_write_text
from sb3_flocking.hyperparams import DDPG_FILE, ddpg_yaml


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m sb3_flocking.hyperparams",
        description=f"Write {DDPG_FILE.name} (rl-zoo3's hyperparameters) from "
                    "sb3_flocking/settings.py, in a source checkout.")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if the file is not what the settings give")
    args = ap.parse_args(argv)
    text = ddpg_yaml()
    same = DDPG_FILE.is_file() and DDPG_FILE.read_text() == text
    if args.check:
        print(f"{DDPG_FILE}: {'as the settings give' if same else 'differs from the settings'}")
        return 0 if same else 1
    if same:
        print(f"{DDPG_FILE}: unchanged")
        return 0
    if {"site-packages", "dist-packages"} & set(DDPG_FILE.parts):
        ap.error(f"{DDPG_FILE} is an installed package's file (pip's record of it would no "
                 "longer hold): run this in a source checkout, where the file is committed")
    atomic_write_text(DDPG_FILE, text)
    print(DDPG_FILE)
    return 0


if __name__ == "__main__":
    sys.exit(main())
