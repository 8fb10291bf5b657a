"""Versioned weights files (.npz, no pickles): every parameter, sizes, units, settings, provenance.

Version 3 holds the sequence MNN (`predictor.seqmnn`): arrays SEQ_PARAM_NAMES, x_mean, x_scale,
y_scale; meta["kind"] = "seq", meta["features"] (the feature set, its names, sampling and road;
refused in one line when it is not this code's), knots, modes, settings, provenance, references.
`load_model` reads every version (MNNParams for 1-2, SeqMNN for 3); `load_weights` reads 1-2
and refuses 3 in one line naming the version.

Layout (format "roguesim-mnn"): float64 arrays W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L,
beta (`mnn.PARAM_NAMES`), norm_scale; scalars a, dt, hidden_size, format_version; string entries
format and meta (JSON with "settings", "provenance" and "sizes").
Version 2 adds the list of inputs and outputs: meta["inputs"] (input names, `predictor.context`),
meta["horizon"] (the horizon network's output steps; [] for the paper network), meta["outputs"]
(one name per output neuron) and the array out_scale. Version 1 files (the paper network, inputs
dx, dy, outputs the next dx, dy) still load and run.

Every size and setting is bounded and type-checked before anything is allocated: the archive's
member headers are read first and a member whose header claims more than MAX_ELEMENTS values,
or a shape other than the one its name needs, is refused without reading its data.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from roguesim.predictor.atomic_files import atomic_path
from roguesim.predictor.errors import PredictorError
from roguesim.predictor.mnn import N_IO, PARAM_NAMES, MNNParams, param_shapes

FORMAT_NAME = "roguesim-mnn"
FORMAT_VERSION = 2  # what save_weights writes (the paper and horizon networks)
SEQ_FORMAT_VERSION = 3  # what save_model writes for the sequence MNN (predictor.seqmnn)
READABLE_VERSIONS = (1, 2)  # what load_weights reads (MNNParams)
MODEL_VERSIONS = (1, 2, 3)  # what load_model reads
# Bounds on what a weights file may declare (a real network is far below every one of them).
MAX_HIDDEN = 4096
MAX_INPUTS = 256
MAX_HORIZON = 1000
MAX_ELEMENTS = 4_000_000
MAX_META_CHARS = 10_000_000
DEFAULT_WEIGHTS = "synthetic"
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"

_ARRAYS = (*PARAM_NAMES, "norm_scale", "out_scale")


def packaged_weights() -> list[str]:
    """Short names of the weights files shipped in predictor/weights/."""
    if not WEIGHTS_DIR.is_dir():
        return []
    return sorted(p.stem for p in WEIGHTS_DIR.glob("*.npz"))


def packaged_names() -> str:
    """The packaged weights' short names as one comma-separated line (for help texts and errors)."""
    return ", ".join(packaged_weights()) or "none"


def resolve_weights(path_or_name: str | os.PathLike | None) -> Path:
    """The file a path or packaged short name refers to (None -> the default "synthetic")."""
    if path_or_name is None:
        path_or_name = DEFAULT_WEIGHTS
    text = os.fspath(path_or_name)
    # A bare name is a packaged name first: a folder (or extension-less file) of that name in the
    # working directory must not hide the packaged weights.
    bare = os.sep not in text and "/" not in text and not text.endswith(".npz")
    looks_like_path = not bare or (text not in packaged_weights() and Path(text).is_file())
    if looks_like_path:
        path = Path(text)
        if path.is_dir():
            raise PredictorError(f"weights file {text} is a directory, not a .npz weights file")
        if not path.is_file():
            raise PredictorError(f"weights file {text} does not exist")
        return path
    path = WEIGHTS_DIR / f"{text}.npz"
    if not path.is_file():
        available = packaged_names()
        raise PredictorError(
            f"no packaged weights named {text!r} (predictor/weights/{text}.npz is absent; "
            f"available: {available}); pass a path to a .npz file"
        )
    return path


def check_weights_path(path: str | os.PathLike) -> Path:
    """The directory a weights file at `path` would be written to; PredictorError if it cannot be."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise PredictorError(f"weights {path}: directory {directory} does not exist")
    if path.is_dir():
        raise PredictorError(f"weights {path}: is a directory, not a file name")
    if path.suffix.lower() != ".npz":  # a weights file is a NumPy .npz archive, named as one
        raise PredictorError(f"weights {path}: expected a file name ending in .npz")
    return directory


def save_weights(params: MNNParams, path: str | os.PathLike) -> Path:
    """Write `params` to `path` atomically (a temporary file in the same directory, then rename)."""
    path = Path(path)
    meta = {
        "settings": params.settings,
        "provenance": params.provenance,
        "sizes": {"inputs": params.n_inputs, "hidden": params.hidden_size, "outputs": params.n_outputs},
        "inputs": list(params.inputs),
        "horizon": list(params.horizon),
        "outputs": output_names(params),
        "references": params.references,
    }
    try:
        meta_text = json.dumps(meta, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise PredictorError(f"weights {path}: settings/provenance are not plain JSON ({exc})") from exc
    entries: dict[str, np.ndarray] = {name: np.asarray(getattr(params, name)) for name in _ARRAYS}
    entries.update(
        format=np.array(FORMAT_NAME),
        format_version=np.array(FORMAT_VERSION, dtype=np.int64),
        a=np.array(params.a),
        dt=np.array(params.dt),
        hidden_size=np.array(params.hidden_size, dtype=np.int64),
        meta=np.array(meta_text),
    )
    check_weights_path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **entries)  # type: ignore[arg-type]
    return path


def output_names(params: MNNParams) -> list[str]:
    """One name per output neuron: "dx+1", "dy+1" (next difference) or "x@k", "y@k" (horizon step k)."""
    if params.kind == "paper":
        return ["dx+1", "dy+1"]
    return [f"{axis}@{k}" for k in params.horizon for axis in ("x", "y")]


def _scalar(data: Mapping[str, np.ndarray], name: str, where: str, kind: type) -> float | int | str:
    if name not in data:
        raise PredictorError(f"{where}: missing entry {name!r}")
    arr = data[name]
    if arr.shape != ():
        raise PredictorError(f"{where}: entry {name!r} has shape {arr.shape}, expected a scalar")
    try:
        value = kind(arr.item())
    except (TypeError, ValueError, OverflowError):  # OverflowError: int(inf)
        raise PredictorError(f"{where}: entry {name!r} = {arr.item()!r} is not a {kind.__name__}") from None
    if kind is int and value != arr.item():  # 1.5 or "1" would pass int() silently
        raise PredictorError(f"{where}: entry {name!r} = {arr.item()!r} is not an integer")
    return value


def _member_headers(path: Path, where: str) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """(shape, dtype) of every .npy member, read from the headers alone (no data allocated)."""
    out: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    with zipfile.ZipFile(path) as archive:
        members = archive.infolist()
        if len(members) > 64:
            raise PredictorError(f"{where}: {len(members)} archive members, a weights file has at most 64")
        for info in members:
            if not info.filename.endswith(".npy"):
                raise PredictorError(f"{where}: archive member {info.filename!r} is not an array (.npy)")
            with archive.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                elif version in ((2, 0), (3, 0)):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
                else:  # pragma: no cover - read_magic refuses other versions itself
                    raise ValueError(f"npy version {version}")
            name = info.filename[: -len(".npy")]
            if dtype.hasobject:
                raise PredictorError(f"{where}: entry {name!r} holds Python objects (pickles are refused)")
            elements = int(np.prod(shape, dtype=object)) if shape else 1
            limit = MAX_META_CHARS if name == "meta" else MAX_ELEMENTS
            if elements > limit or (dtype.kind in "US" and elements * dtype.itemsize > 4 * MAX_META_CHARS):
                raise PredictorError(
                    f"{where}: entry {name!r} claims shape {tuple(shape)} ({elements} values); refused "
                    f"before reading (a weights file holds at most {limit})"
                )
            out[name] = (tuple(int(d) for d in shape), dtype)
    return out


def _meta_value(meta: dict, key: str, kind: type, where: str, default):
    value = meta.get(key, default)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise PredictorError(f"{where}: meta[{key!r}] = {value!r:.80}, expected a {kind.__name__}")
    return value


# What NumPy's zip reader raises on a damaged archive: zipfile raises NotImplementedError for a
# member stored with a compression method it lacks and RuntimeError for an encrypted one.
_DAMAGED = (
    OSError,
    ValueError,
    EOFError,
    zipfile.BadZipFile,
    zlib.error,
    RuntimeError,
    NotImplementedError,
)
_SCALARS = ("format", "format_version", "hidden_size", "a", "dt", "meta")


def _damaged(where: str, exc: BaseException) -> PredictorError:
    return PredictorError(f"{where}: not a readable .npz file ({' '.join(str(exc).split())[:200]})")


def _archive_headers(path: Path, where: str) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """The archive's member headers, after checking it is a zip archive at all."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as exc:
        raise PredictorError(f"{where}: cannot read ({exc.strerror or exc})") from exc
    if head != b"PK\x03\x04":
        # Not a zip archive (a PNG, a bare .npy, random bytes): np.load would try a pickle or an
        # array and fail with a misleading message, so refuse here.
        raise PredictorError(
            f"{where}: not a readable .npz file (a weights file is a zip archive; "
            f"this one starts with {head!r})"
        )
    try:
        headers = _member_headers(path, where)
    except _DAMAGED as exc:  # damaged archives: bad headers, CRC, deflate data, "encrypted"
        raise _damaged(where, exc) from None
    for name in _SCALARS:
        if name in headers and headers[name][0] != ():
            raise PredictorError(f"{where}: entry {name!r} has shape {headers[name][0]}, expected a scalar")
    return headers


def _read(path: Path, where: str, headers: Mapping[str, Any], names: Iterable[str]) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {name: npz[name] for name in names if name in headers}
    except _DAMAGED as exc:
        raise _damaged(where, exc) from None


def _version_and_hidden(data: Mapping[str, np.ndarray], where: str) -> tuple[int, int]:
    """The format version (one this reader returns) and the hidden size."""
    fmt = data.get("format")
    if fmt is None or fmt.dtype.kind not in "US" or str(fmt.item()) != FORMAT_NAME:
        raise PredictorError(
            f"{where}: not a roguesim MNN weights file (format entry missing or not {FORMAT_NAME!r})"
        )
    version = int(_scalar(data, "format_version", where, int))
    if version == SEQ_FORMAT_VERSION:
        raise PredictorError(
            f"{where}: format version {version} holds the sequence MNN, not the paper/horizon network "
            f"this reader returns; load it with roguesim.predictor.weights_io.load_model"
        )
    if version not in READABLE_VERSIONS:
        raise PredictorError(
            f"{where}: format version {version} is not supported (this version reads "
            f"{', '.join(map(str, READABLE_VERSIONS))})"
        )
    H = int(_scalar(data, "hidden_size", where, int))
    if not 1 <= H <= MAX_HIDDEN:
        raise PredictorError(f"{where}: hidden_size {H}, expected 1..{MAX_HIDDEN}")
    return version, H


def _meta(data: Mapping[str, np.ndarray], where: str) -> dict:
    if "meta" not in data:
        raise PredictorError(f"{where}: missing entry 'meta'")
    if data["meta"].dtype.kind not in "US":
        raise PredictorError(f"{where}: entry 'meta' is not a string")
    try:
        meta = json.loads(str(_scalar(data, "meta", where, str)))
    except (json.JSONDecodeError, RecursionError) as exc:
        raise PredictorError(f"{where}: entry 'meta' is not valid JSON ({str(exc)[:100]})") from None
    if not isinstance(meta, dict):
        raise PredictorError(f"{where}: entry 'meta' must be a JSON object")
    return meta


def _layout(meta: dict, version: int, where: str) -> tuple[list, list]:
    """The network's input names and horizon steps (version 1: the paper's two inputs, no horizon)."""
    if version < 2:
        return ["dx", "dy"], []
    inputs = _meta_value(meta, "inputs", list, where, None)
    horizon = _meta_value(meta, "horizon", list, where, None)
    if not 2 <= len(inputs) <= MAX_INPUTS or not all(isinstance(v, str) and len(v) < 100 for v in inputs):
        raise PredictorError(f"{where}: meta['inputs'] must list 2..{MAX_INPUTS} input names")
    if len(horizon) > MAX_HORIZON or not all(
        isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= 100_000 for k in horizon
    ):
        raise PredictorError(f"{where}: meta['horizon'] must list at most {MAX_HORIZON} steps 1..100000")
    return inputs, horizon


def _check_headers(headers: Mapping[str, Any], shapes: Mapping[str, tuple], where: str, detail: str) -> None:
    """Every array present, numeric and of its shape, before any array's data is read."""
    for name, shape in shapes.items():
        if name not in headers:
            raise PredictorError(f"{where}: missing array {name!r}")
        got, dtype = headers[name]
        if dtype.kind not in "fiu":
            raise PredictorError(f"{where}: array {name!r} has dtype {dtype}, expected numbers")
        if got != shape:
            raise PredictorError(f"{where}: array {name!r} has shape {got}, expected {shape} for {detail}")


def _checked_arrays(raw: Mapping[str, np.ndarray], where: str) -> dict[str, np.ndarray]:
    """The arrays as float64: finite, memory factors in [0, 1], scales positive."""
    arrays = {}
    for name, arr in raw.items():
        arr = arr.astype(np.float64)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise PredictorError(
                f"{where}: array {name!r} has a non-finite value "
                f"{float(arr.flat[bad[0]])!r} at flat index {bad[0]}"
            )
        arrays[name] = arr
    for name in ("alpha_i", "alpha_h", "alpha_L", "beta"):
        bad = np.flatnonzero((arrays[name] < 0.0) | (arrays[name] > 1.0))
        if bad.size:
            raise PredictorError(
                f"{where}: {name}[{bad[0]}] = {float(arrays[name][bad[0]])!r} is "
                f"outside [0, 1] (the network's stability condition)"
            )
    for name in ("norm_scale", "out_scale"):
        if name in arrays and np.any(arrays[name] <= 0.0):
            raise PredictorError(f"{where}: {name} {arrays[name].tolist()} must be > 0")
    return arrays


def _positive_scalars(data: Mapping[str, np.ndarray], where: str) -> dict[str, float]:
    scalars = {}
    for name in ("a", "dt"):
        value = float(_scalar(data, name, where, float))
        if not np.isfinite(value) or value <= 0.0:
            raise PredictorError(f"{where}: {name} = {value!r}, expected a positive number")
        scalars[name] = value
    return scalars


def load_weights(path_or_name: str | os.PathLike | None = None) -> MNNParams:
    """Read and validate a weights file (a path, or a packaged short name; None -> "synthetic")."""
    path = resolve_weights(path_or_name)
    where = f"weights file {path}"
    # Scalars and the metadata first, sizes from them, every array's header checked against the
    # sizes: only then is any array's data read.
    headers = _archive_headers(path, where)
    data = _read(path, where, headers, _SCALARS)
    version, H = _version_and_hidden(data, where)
    meta = _meta(data, where)
    settings = _meta_value(meta, "settings", dict, where, {})
    provenance = _meta_value(meta, "provenance", dict, where, {})
    references = _meta_value(meta, "references", dict, where, {})
    inputs, horizon = _layout(meta, version, where)
    n_in = len(inputs)
    n_out = 2 * len(horizon) if horizon else N_IO
    shapes = dict(param_shapes(n_in, H, n_out), norm_scale=(n_in,))
    if version >= 2:
        shapes["out_scale"] = (n_out,)
    detail = f"hidden_size {H}" + (f", {n_in} inputs and {n_out} outputs" if version >= 2 else "")
    _check_headers(headers, shapes, where, detail)
    arrays = _checked_arrays(_read(path, where, headers, shapes), where)
    scalars = _positive_scalars(data, where)
    warmup = settings.get("warmup", 0)
    if isinstance(warmup, bool) or not isinstance(warmup, int) or not 0 <= warmup <= 100_000:
        raise PredictorError(f"{where}: settings['warmup'] = {warmup!r:.80}, expected an integer 0..100000")
    try:
        return MNNParams(
            **arrays,  # type: ignore[arg-type]  # the names checked above are MNNParams' fields
            **scalars,  # type: ignore[arg-type]
            settings=settings,
            provenance=provenance,
            references=references,
            inputs=tuple(inputs),
            horizon=tuple(horizon),
        )
    except PredictorError as exc:
        raise PredictorError(f"{where}: {exc}") from None


def save_model(model, path: str | os.PathLike) -> Path:
    """Write a sequence MNN (format version 3) or a paper/horizon network (version 2) atomically."""
    from roguesim.predictor.seqmnn import SEQ_PARAM_NAMES, SeqMNN

    if not isinstance(model, SeqMNN):
        return save_weights(model, path)
    path = Path(path)
    meta = {
        "kind": "seq",
        "features": model.features.to_json(),
        "knots": list(model.knots),
        "modes": model.modes,
        "settings": model.settings,
        "provenance": model.provenance,
        "references": model.references,
    }
    try:
        meta_text = json.dumps(meta, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise PredictorError(f"weights {path}: settings/provenance are not plain JSON ({exc})") from exc
    entries: dict[str, Any] = {name: np.asarray(model.params[name], np.float64) for name in SEQ_PARAM_NAMES}
    entries.update(
        x_mean=model.x_mean,
        x_scale=model.x_scale,
        y_scale=model.y_scale,
        sigma_scale=model.sigma_scale,
        format=np.array(FORMAT_NAME),
        format_version=np.array(SEQ_FORMAT_VERSION, dtype=np.int64),
        dt=np.array(model.dt),
        hidden_size=np.array(model.hidden_size, dtype=np.int64),
        meta=np.array(meta_text),
    )
    check_weights_path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **entries)  # type: ignore[arg-type]
    return path


def load_model(path_or_name: str | os.PathLike | None = None):
    """Any weights file: MNNParams (format versions 1-2) or SeqMNN (version 3); one line on bad input."""
    path = resolve_weights(path_or_name)
    where = f"weights file {path}"
    try:
        headers = _member_headers(path, where) if zipfile.is_zipfile(path) else {}
        version_of = None
        if "format_version" in headers and headers["format_version"][0] == ():
            with np.load(path, allow_pickle=False) as npz:
                version_of = int(npz["format_version"])
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError, RuntimeError):
        version_of = None
    if version_of != SEQ_FORMAT_VERSION:
        if version_of is not None and version_of not in MODEL_VERSIONS:
            raise PredictorError(
                f"{where}: format version {version_of} is not supported (this version reads "
                f"{', '.join(map(str, MODEL_VERSIONS))})"
            )
        return load_weights(path)  # versions 1-2, and every refusal of a damaged file
    return _load_seq(path, where, headers)


def _load_seq(path: Path, where: str, headers: dict):
    from roguesim.predictor.features import FRAME_FEATURES, FeatureConfig
    from roguesim.predictor.seqmnn import SEQ_PARAM_NAMES, SeqMNN, n_outputs, seq_shapes

    with np.load(path, allow_pickle=False) as npz:
        if "meta" not in headers or headers["meta"][0] != () or npz["meta"].dtype.kind not in "US":
            raise PredictorError(f"{where}: missing or malformed entry 'meta'")
        try:
            meta = json.loads(str(npz["meta"].item()))
        except (json.JSONDecodeError, RecursionError) as exc:
            raise PredictorError(f"{where}: entry 'meta' is not valid JSON ({str(exc)[:100]})") from None
        if not isinstance(meta, dict) or meta.get("kind") != "seq":
            raise PredictorError(f"{where}: format version 3 without meta['kind'] = 'seq'")
        features = FeatureConfig.from_json(meta.get("features"), where)
        knots, modes = meta.get("knots"), meta.get("modes")
        if not (
            isinstance(knots, list)
            and 1 <= len(knots) <= MAX_HORIZON
            and all(isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in knots)
            and isinstance(modes, int)
            and 1 <= modes <= 64
        ):
            raise PredictorError(f"{where}: meta['knots'] / meta['modes'] malformed")
        H = int(npz["hidden_size"]) if "hidden_size" in headers else -1
        if not 1 <= H <= MAX_HIDDEN:
            raise PredictorError(f"{where}: hidden_size {H}, expected 1..{MAX_HIDDEN}")
        F = len(FRAME_FEATURES)
        shapes = dict(
            seq_shapes(F, H, n_outputs(modes, len(knots))),
            x_mean=(F,),
            x_scale=(F,),
            y_scale=(len(knots), 2),
            sigma_scale=(len(knots), 2),
        )
        arrays = {}
        for name, shape in shapes.items():
            if name not in headers:
                raise PredictorError(f"{where}: missing array {name!r}")
            if headers[name][0] != shape or headers[name][1].kind not in "fiu":
                raise PredictorError(
                    f"{where}: array {name!r} has shape {headers[name][0]}, expected {shape}"
                )
            arr = npz[name].astype(np.float64)
            if not np.all(np.isfinite(arr)):
                raise PredictorError(f"{where}: array {name!r} has a non-finite value")
            arrays[name] = arr
        dt = float(npz["dt"]) if "dt" in headers else float("nan")
    if not np.isfinite(dt) or dt <= 0:
        raise PredictorError(f"{where}: dt = {dt!r}, expected a positive number")
    if any(np.any(arrays[k] <= 0) for k in ("x_scale", "y_scale", "sigma_scale")):
        raise PredictorError(f"{where}: x_scale, y_scale and sigma_scale must be > 0")
    try:
        return SeqMNN(
            params={n: arrays[n] for n in SEQ_PARAM_NAMES},
            x_mean=arrays["x_mean"],
            x_scale=arrays["x_scale"],
            y_scale=arrays["y_scale"],
            sigma_scale=arrays["sigma_scale"],
            knots=tuple(knots),
            modes=modes,
            dt=dt,
            features=features,
            settings=dict(meta.get("settings") or {}),
            provenance=dict(meta.get("provenance") or {}),
            references=dict(meta.get("references") or {}),
        )
    except PredictorError as exc:
        raise PredictorError(f"{where}: {exc}") from None
