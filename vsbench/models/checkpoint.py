"""Checkpoints: weights as safetensors beside a JSON file that says how to rebuild the model.

``save_checkpoint(model, "RUN/best")`` writes ``RUN/best.safetensors`` and ``RUN/best.json``;
``load_checkpoint("RUN/best")`` rebuilds the model (random init, then the stored weights).
Loading never unpickles: safetensors holds bare tensors, the JSON plain data.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from vsbench.atomic import atomic_write, write_json_atomic
from vsbench.errors import UsageError, VsbenchError

FORMAT = "vsbench-checkpoint/1"


class CheckpointError(VsbenchError):
    """A checkpoint that cannot be used: corrupted, or saved from another model."""


def checkpoint_paths(path: str | Path) -> tuple[Path, Path]:
    """``(weights, metadata)`` paths of a checkpoint named by either file, its stem or a run
    folder (which means its ``best`` checkpoint)."""
    path = Path(path)
    if path.is_dir():
        path = path / "best"
    if path.suffix in (".safetensors", ".json"):
        path = path.with_suffix("")
    return path.with_name(path.name + ".safetensors"), path.with_name(path.name + ".json")


def save_checkpoint(model: Any, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
    """Write the model's weights and ``metadata`` (plain JSON data); returns the weights path."""
    from safetensors.torch import save_file

    weights, meta_path = checkpoint_paths(path)
    state = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    header = {"format": FORMAT, "encoder": model.encoder_name}
    meta = {
        "format": FORMAT,
        "encoder": model.encoder_name,
        "heads": model.head_specs,
        "input_mean": model.input_mean.flatten().tolist(),
        "input_std": model.input_std.flatten().tolist(),
        "weights_file": weights.name,
        **(metadata or {}),
    }
    atomic_write(weights, lambda temp: save_file(state, str(temp), metadata=header))
    write_json_atomic(meta_path, meta)
    return weights


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The JSON metadata of a checkpoint, checked for the fields a model rebuild needs."""
    _, meta_path = checkpoint_paths(path)
    if not meta_path.is_file():
        raise UsageError(f"no checkpoint metadata {meta_path}")
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"checkpoint metadata {meta_path} is corrupted: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{meta_path} is not a vsbench checkpoint (no format {FORMAT!r})")
    for field in ("encoder", "heads"):
        if field not in meta:
            raise CheckpointError(f"checkpoint metadata {meta_path} lacks field '{field}'")
    return meta


def load_weights(model: Any, path: str | Path) -> None:
    """Load a checkpoint's weights into ``model``; it must come from the same encoder and heads."""
    from safetensors import safe_open

    weights, _ = checkpoint_paths(path)
    if not weights.is_file():
        raise UsageError(f"no checkpoint weights {weights}")
    try:
        with safe_open(str(weights), framework="pt") as handle:
            header = handle.metadata() or {}
            state = {key: handle.get_tensor(key) for key in handle.keys()}  # noqa: SIM118
    except Exception as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CheckpointError(
            f"checkpoint weights {weights} are corrupted or not safetensors: {detail}"
        ) from exc
    saved = header.get("encoder", "")
    if saved != model.encoder_name:
        raise CheckpointError(
            f"checkpoint {weights} was saved from encoder '{saved}', not '{model.encoder_name}'"
        )
    expected = model.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    wrong = [k for k in expected if k in state and state[k].shape != expected[k].shape]
    if missing or unexpected or wrong:
        first = (missing or unexpected or wrong)[0]
        raise CheckpointError(
            f"checkpoint {weights} does not fit this {model.encoder_name} model "
            f"({len(missing)} missing, {len(unexpected)} unexpected, {len(wrong)} mis-shaped "
            f"tensors; first: {first})"
        )
    model.load_state_dict(state)


def load_checkpoint(path: str | Path, *, encoder: str | None = None) -> tuple[Any, dict[str, Any]]:
    """Rebuild the model a checkpoint was saved from; returns ``(model, metadata)``.

    With ``encoder`` given, a checkpoint of another encoder is refused.
    """
    from vsbench.models.factory import create_model

    meta = read_metadata(path)
    if encoder is not None and meta["encoder"] != encoder:
        weights, _ = checkpoint_paths(path)
        raise CheckpointError(
            f"checkpoint {weights} was saved from encoder '{meta['encoder']}', not '{encoder}'"
        )
    model = create_model(meta["encoder"], meta["heads"], pretrained=False)
    load_weights(model, path)
    if meta.get("stem_frozen"):
        model.encoder.freeze_stem()
    model.provenance = dict(meta.get("provenance", {}).get("model", model.provenance))
    model.eval()
    return model, meta
