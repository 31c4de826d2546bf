"""``cabletouch models check [--config FILE]``: open the configured foundation
models before a first foundation-mode run.

For the detector (Florence-2) and the segmenter (SAM2) it prints the folder,
the family and variant detected, every graph file with each input and output
(name, dtype, shape), the tokenizer and the decoding settings, and the
execution providers that are active. Exit 0 when both load and match their
families; exit 2 with one line naming what is missing or mismatched (the
folder and the file names looked for, or the tensors a file lacks).
"""

from __future__ import annotations

import argparse
import re
import sys
import warnings

_CACHE = re.compile(r"^(past_key_values|present)\.(\d+)\.(decoder|encoder)\.(key|value)$")


def _print_specs(direction: str, specs) -> None:
    """One line per tensor; a key/value cache's tensors as one line per part."""
    groups: dict[tuple, list] = {}
    for spec in specs:
        m = _CACHE.match(spec.name)
        if m is None:
            print(f"    {direction} {spec}")
            continue
        groups.setdefault((m.group(1), m.group(3)), []).append((int(m.group(2)), spec))
    for (prefix, part), items in groups.items():
        layers = sorted({i for i, _ in items})
        first = items[0][1]
        dims = ", ".join(str(d) for d in first.shape)
        print(
            f"    {direction} {prefix}.{{{layers[0]}..{layers[-1]}}}.{part}.{{key,value}} "
            f"{first.dtype.name} [{dims}] ({len(items)} tensors)"
        )


def _print_session(label: str, path, session) -> None:
    from perception.onnx_session import input_specs, output_specs

    print(f"  {label}: {path}")
    _print_specs("in ", input_specs(session).values())
    _print_specs("out", output_specs(session).values())


def _precision(session) -> str:
    from perception.onnx_session import input_specs

    floats = {s.dtype.name for s in input_specs(session).values() if s.dtype.kind == "f"}
    return "/".join(sorted(floats)) or "no float inputs"


def check_models(cfg) -> None:
    """Open both models of ``cfg.perception`` and print what was found; raises
    ``FileNotFoundError``/``ValueError`` with one line on the first problem."""
    from perception.segment_foundation import FoundationSegmenter

    seg = FoundationSegmenter(**cfg.perception.foundation_options())
    fl, sam = seg.florence, seg.sam2
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fl.connect()
        sam.connect()
    vision = fl.sessions["vision_encoder"]
    print(
        f"detector: Florence-2 (onnx-community), variant {fl.variant} "
        f"({_precision(vision)} inputs), folder {fl.model_dir}"
    )
    for graph, session in fl.sessions.items():
        _print_session(graph, fl.files[graph], session)
    tok, gen = fl.tokenizer, fl.generation
    print(
        f"  tokenizer: {fl.files['tokenizer']} ({tok.vocab_size} ids, <loc_0> = "
        f"{tok.token_id('<loc_0>')} ... <loc_999> = {tok.token_id('<loc_999>')})"
    )
    print(
        f"  decoding: {gen.num_beams} beam(s), no_repeat_ngram_size "
        f"{gen.no_repeat_ngram_size}, at most {gen.max_new_tokens} new tokens"
    )
    enc = sam.sessions["encoder"]
    print(
        f"segmenter: SAM2 ({sam.family}), variant {sam.variant} ({_precision(enc)} inputs), "
        f"folder {sam.model_dir}"
    )
    _print_session("encoder", sam.files["encoder"], enc)
    _print_session("decoder", sam.files["decoder"], sam.sessions["decoder"])
    print(
        f"providers: {', '.join(vision.get_providers())} (asked: "
        f"{', '.join(cfg.perception.providers)})"
    )
    for w in caught:
        print(f"warning: {w.message}")


def _models_check(args: argparse.Namespace) -> int:
    from app.config import load_config
    from perception.onnx_session import ModelInterfaceError
    from perception.tokenizer import TokenizerError

    cfg = load_config(args.config)
    try:
        check_models(cfg)
    except (FileNotFoundError, ModelInterfaceError, TokenizerError, ValueError, KeyError) as err:
        msg = str(err).strip("'\"").splitlines()[0]
        print(f"cabletouch models check: error: {msg}", file=sys.stderr)
        return 2
    print("ok: both models load and match their families")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``models check`` to the ``cabletouch`` command line."""
    p = sub.add_parser("models", help="check the foundation-model files")
    msub = p.add_subparsers(dest="models_cmd", required=True)
    check = msub.add_parser(
        "check",
        help="open the configured Florence-2 and SAM2 files and print their inputs and outputs",
    )
    check.add_argument("--config", default=None, help="cell YAML (default: config/cell.sim.yaml)")
    check.set_defaults(func=_models_check)
