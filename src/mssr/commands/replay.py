"""``mssr replay FILE``: feed a recorded run's measurements back through the same fusion.

The recording (from ``mssr demo --record``) holds every measurement the fusion consumed;
replaying it prints the same table (or JSON) as the original run, bit for bit.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from mssr.commands import demo
from mssr.commands._options import add_command, check_output_dir
from mssr.errors import ConfigurationError
from mssr.experiment import Recording, replay


def register(sub: Any) -> None:
    """Add the ``replay`` subcommand."""
    p = add_command(sub, "replay")
    p.add_argument("file", help="the recording (.mcap; an old .npz is still read)")
    from mssr.commands._recording import add_replay_arguments

    add_replay_arguments(p)  # --config FILE.toml, --record OUT.mcap
    p.add_argument("--plot-dir", metavar="DIR", help="write the figures (PNG) into DIR")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Replay ``args.file`` and print the table (or JSON); returns 0."""
    from mssr.commands._recording import is_mcap, replay_command

    if is_mcap(args.file):  # MCAP: mssr.record (docs/recording.md)
        return replay_command(args)
    if args.config or args.record:
        raise ConfigurationError(f"--config and --record replay MCAP recordings; "
                                 f"{args.file!r} is not one")
    if args.plot_dir:
        check_output_dir(args.plot_dir, "--plot-dir")
    result = replay(Recording.load(args.file))
    figures = demo.write_outputs(result, args.plot_dir) if args.plot_dir else []
    if args.json:
        print(json.dumps(result.to_json_dict()))
    else:
        print(result.table())
        for f in figures:
            print(f"wrote {f}")
    return 0
