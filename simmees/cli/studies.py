"""Verbs of the paper's studies and pictures: ``ablation``, ``show``, ``corner-cases``,
``view``."""

from __future__ import annotations

import argparse
import logging

from simmees.cli.common import (
    CliError,
    require_dataset,
    worker_options,
)

log = logging.getLogger("simmees")


def cmd_ablation(args: argparse.Namespace) -> int:
    """The paper's Table II study (:mod:`simmees.studies.ablation`): generate, rates,
    full-fidelity reruns."""
    from simmees.studies.ablation import render_markdown, run_ablation, splice_doc

    if args.scenes < 1:
        raise CliError(f"--scenes must be a positive number of scenes, got {args.scenes}")
    base = None
    if args.config:
        from simmees.config import get_preset, load_config

        base = load_config(args.config, base=get_preset(args.preset))
    command = f"simmees ablation --out {args.out} --scenes {args.scenes}" + (
        f" --config {args.config}" if args.config else "") + (
        f" --sample {args.sample}" if args.sample != 30 else "") + (
        " --faithful" if args.faithful else "") + (
        " --authors-standoffs" if args.authors_standoffs else "") + (
        f" --generation-seed {args.generation_seed}" if args.generation_seed is not None else "")
    rep = run_ablation(args.out, scenes=args.scenes, cfg=base, workers=args.workers,
                       sample=args.sample, seed=args.seed, progress=not args.quiet,
                       command=command, faithful=args.faithful,
                       generation_seed=args.generation_seed,
                       their_standoffs=args.authors_standoffs)
    text = render_markdown(rep)
    print(text)
    if args.doc:
        print(f"wrote {splice_doc(args.doc, text)}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    """One frame as a PNG: RGB + outlines + grasps, depth, segmented cloud
    (:mod:`simmees.studies.show`)."""
    from simmees.studies.show import show_frame

    require_dataset(args.dir)
    try:
        path = show_frame(args.dir, args.scene, args.frame, args.out,
                          end_effector=args.end_effector, max_grasps=args.max_grasps)
    except (ValueError, KeyError, FileNotFoundError) as exc:
        raise CliError(str(exc)) from None
    print(f"wrote {path}")
    return 0


def cmd_corner_cases(args: argparse.Namespace) -> int:
    """The paper's Fig. 6 corner cases with both seal models' verdicts, rendered to PNGs."""
    from simmees.studies.corner_cases import evaluate_cases, render_cases, verdict_table

    results = evaluate_cases()
    print(verdict_table(results))
    for path in render_cases(results, args.out):
        print(f"wrote {path}")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add this module's verbs to the ``simmees`` parser."""
    p = sub.add_parser("ablation", help="the paper's Table II study: rates beside the paper's, "
                       "findings, full-fidelity reruns of disagreements")
    p.add_argument("--out", required=True, help="study folder (data/, ablation.json, "
                   "reproduction.md)")
    p.add_argument("--scenes", type=int, default=20, help="scenes (default 20)")
    p.add_argument("--preset", default="demo", help="base preset for --config (default demo)")
    p.add_argument("--config", help="TOML/YAML/JSON config to use instead of the study's own")
    p.add_argument("--sample", type=int, default=30,
                   help="disagreeing candidates rerun at full fidelity per variant (default 30)")
    p.add_argument("--seed", type=int, default=0, help="seed of that sample")
    p.add_argument("--faithful", action="store_true",
                   help="the paper-faithful configuration: the authors' density (the jaws: "
                   "600 kg/m³, not their 50), floor-drop grasp trial, no shake, their lift "
                   "criteria, PhysX's finger friction, 300 solver iterations in the jaw "
                   "trials, their middle-box check between the fingers, their ring of rays "
                   "for the cup's approach (docs/reproduction.md)")
    p.add_argument("--authors-standoffs", action="store_true",
                   help="the Fetch's standoffs of the authors' code (fingertips 1-7 cm past "
                   "the point) instead of the paper's 0 to the 6 cm finger depth")
    p.add_argument("--generation-seed", type=int, default=None,
                   help="seed of the generated scenes (default the config's, 0)")
    p.add_argument("--doc", help="also splice the result into this markdown file "
                   "(between its generated markers)")
    worker_options(p)
    p.set_defaults(func=cmd_ablation)

    p = sub.add_parser("show", help="one frame as a PNG: RGB + outlines + grasps, depth, cloud")
    p.add_argument("dir", help="dataset folder")
    p.add_argument("--scene", type=int, required=True, help="scene id")
    p.add_argument("--frame", type=int, required=True, help="frame number within the scene")
    p.add_argument("--end-effector", help="whose grasps to draw (default: the first stored)")
    p.add_argument("--max-grasps", type=int, default=300, help="draw at most this many")
    p.add_argument("--out", required=True, help="PNG to write")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("corner-cases", help="the paper's Fig. 6 corner cases, both seal models")
    p.add_argument("--out", required=True, help="folder for the PNGs (the docs' pictures: "
                   "--out docs/images)")
    p.set_defaults(func=cmd_corner_cases)

    from simmees.cli.view import add_view_parser

    add_view_parser(sub)
