"""Linear dynamical systems: the model type, simulation, block combination, plain-data files."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .limits import check_magnitude

FILE_FORMAT = "motion_lds.LDS"
FILE_VERSION = 1
FILE_SUFFIXES = (".npz", ".json")
_MATRIX_NAMES = ("A", "B", "C", "D", "x0", "output_offset", "input_offset")


@dataclass(frozen=True, eq=False)
class LDS:
    """A discrete-time linear dynamical system with offsets, in the units of its data.

    Attributes
    ----------
    A : (n_states, n_states) float array
    B : (n_states, n_inputs) float array
    C : (n_outputs, n_states) float array
    D : (n_outputs, n_inputs) float array
    x0 : (n_states,) float array
        Initial state of the (first) identification clip.
    output_offset : (n_outputs,) float array
        Mean of the identification output, in the output's units.
    input_offset : (n_inputs,) float array
        Mean of the identification input, in the input's units.
    dt : float
        Sampling interval [s] (1.0 when unknown).
    diagnostics : dict
        JSON-compatible facts about the identification (singular values, horizon,
        method, chosen order, fit, ...). Not used for simulation.

    Notes
    -----
    With ``v[t] = u[t] - input_offset`` the system is

    .. math::

        x[t+1] = A x[t] + B v[t], \\qquad y[t] = C x[t] + D v[t] + \\text{output\\_offset},

    with ``x[0] = x0``. An output-only model has ``n_inputs == 0`` (B is (n, 0), D is (p, 0)).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    output_offset: np.ndarray
    input_offset: np.ndarray
    dt: float = 1.0
    diagnostics: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        arrays = {name: _real_array(name, getattr(self, name)) for name in _MATRIX_NAMES}
        n_states = arrays["A"].shape[0] if arrays["A"].ndim == 2 else -1
        n_outputs = arrays["output_offset"].shape[0] if arrays["output_offset"].ndim == 1 else -1
        n_inputs = arrays["input_offset"].shape[0] if arrays["input_offset"].ndim == 1 else -1
        expected = {"A": (n_states, n_states), "B": (n_states, n_inputs), "C": (n_outputs, n_states),
                    "D": (n_outputs, n_inputs), "x0": (n_states,), "output_offset": (n_outputs,),
                    "input_offset": (n_inputs,)}
        for name, shape in expected.items():
            if arrays[name].shape != shape or min(shape, default=0) < 0:
                raise ValueError(f"LDS: {name} has shape {arrays[name].shape}, expected {shape} "
                                 f"(n_states from A, n_outputs from output_offset, n_inputs from input_offset)")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"LDS: dt must be positive and finite, got {self.dt}")
        for name, array in arrays.items():
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "diagnostics", dict(self.diagnostics))

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def spectral_radius(self) -> float:
        """Largest eigenvalue modulus of A (0.0 for a system without states)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A)))) if self.n_states else 0.0

    @property
    def is_stable(self) -> bool:
        """True when every eigenvalue of A lies strictly inside the unit circle."""
        return self.spectral_radius < 1.0

    def simulate(self, u=None, x0=None, *, n_frames: int | None = None) -> np.ndarray:
        """Output of the system driven by ``u`` from ``x0``.

        Parameters
        ----------
        u : (n_frames, n_inputs) array, or None
            Input in the input's units. None only for an output-only model, then
            ``n_frames`` gives the length.
        x0 : (n_states,) array, optional
            Initial state; defaults to the model's ``x0``.
        n_frames : int, optional
            Number of frames when ``u`` is None.

        Returns
        -------
        (n_frames, n_outputs) float array
            Output in the units of the identification output.

        Raises
        ------
        ValueError
            Bad shapes or values, or a simulation that diverges (an unstable A driven long
            enough) until the output is no longer finite; never a NaN or inf result.

        Notes
        -----
        The state recursion ``x[t+1] = A x[t] + B v[t]`` is sequential; on long clips it runs
        lifted by chunks of about sqrt(n_frames) frames (:func:`_state_sequence`), so its Python
        steps grow like sqrt(n_frames); the output map is one matrix product.
        """
        v = self._centered_input(u, n_frames)
        x0 = self.x0 if x0 is None else _vector("x0", x0, self.n_states)
        with np.errstate(over="ignore", invalid="ignore"):  # divergence is reported below, not warned
            states = _state_sequence(self.A, v @ self.B.T, x0)
            y = states @ self.C.T + v @ self.D.T + self.output_offset
        bad = ~np.isfinite(y)
        if bad.any():
            raise ValueError(f"LDS: simulation diverged: output not finite from frame {np.argwhere(bad)[0][0]} of "
                             f"{y.shape[0]} (spectral radius {self.spectral_radius:.6g})")
        return y

    def estimate_initial_state(self, y, u=None) -> np.ndarray:
        """Least-squares initial state for one clip: the x0 for which ``simulate(u, x0)`` best matches y.

        Parameters
        ----------
        y : (n_frames, n_outputs) array
        u : (n_frames, n_inputs) array, or None for an output-only model

        Returns
        -------
        (n_states,) float array
            ``argmin_x0 sum_t |y[t] - C A^t x0 - (forced response)[t]|^2``.
        """
        y = _matrix("y", y, self.n_outputs)
        v = self._centered_input(u, y.shape[0])
        if v.shape[0] != y.shape[0]:
            raise ValueError(f"y has {y.shape[0]} frames but u has {v.shape[0]}")
        if self.n_states == 0:  # a static model has no state to estimate
            return np.zeros(0)
        forced = self.simulate(u, np.zeros(self.n_states), n_frames=y.shape[0])
        observability = free_response(self.A, self.C, y.shape[0])  # (T, p, n)
        regressor = observability.reshape(-1, self.n_states)
        x0, *_ = np.linalg.lstsq(regressor, (y - forced).ravel(), rcond=None)
        return x0

    def _centered_input(self, u, n_frames) -> np.ndarray:
        if u is None:
            if self.n_inputs:
                raise ValueError(f"u is None but the model has {self.n_inputs} inputs")
            if n_frames is None:
                raise ValueError("u is None: give n_frames for an output-only model")
            return np.zeros((int(n_frames), 0))
        return _matrix("u", u, self.n_inputs) - self.input_offset


def free_response(A: np.ndarray, C: np.ndarray, n_frames: int) -> np.ndarray:
    """``C A^t`` for t = 0 .. n_frames-1 as a (n_frames, n_outputs, n_states) array."""
    powers = np.empty((n_frames,) + A.shape)
    current = np.eye(A.shape[0])
    for t in range(n_frames):
        powers[t] = current
        current = A @ current
    return C @ powers


_LIFT_MIN_FRAMES = 96  # below this the plain recursion is as fast as the lifted one (measured, n_states 2-24)


def _state_sequence(A: np.ndarray, forcing: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """x[0] = x0, x[t+1] = A x[t] + forcing[t]; (n_frames, n_states) from (n_frames, n_states) forcing.

    Long sequences are *lifted*: cut into K ~ sqrt(n_frames) chunks of K frames, each chunk's
    forced response from a zero start is stepped for all chunks at once (K matrix products),
    the chunk starts follow ``s[c+1] = A^K s[c] + end[c]`` (n_frames / K small steps), and the
    states are stepped again from the starts for all chunks at once. That is about 3 sqrt(n_frames)
    Python steps instead of n_frames (5-25x faster from 1000 frames), the same arithmetic to
    rounding. An ``A^K`` that overflows (spectral radius in the thousands) falls back to the loop.
    """
    n_frames, n_states = forcing.shape
    if n_frames >= _LIFT_MIN_FRAMES and n_states:
        chunk = int(np.ceil(np.sqrt(n_frames)))
        with np.errstate(over="ignore", invalid="ignore"):
            lifted = np.linalg.matrix_power(A, chunk)
        if np.isfinite(lifted).all():
            return _lifted_state_sequence(A, lifted, chunk, forcing, x0)
    return _stepped_state_sequence(A, forcing, x0)


def _stepped_state_sequence(A: np.ndarray, forcing: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """:func:`_state_sequence` one frame at a time."""
    states = np.empty((forcing.shape[0], A.shape[0]))
    current = np.array(x0, dtype=np.float64)
    transposed = np.ascontiguousarray(A.T)
    for t in range(forcing.shape[0]):
        states[t] = current
        current = current @ transposed + forcing[t]
    return states


def _lifted_state_sequence(A: np.ndarray, lifted: np.ndarray, chunk: int, forcing: np.ndarray,
                           x0: np.ndarray) -> np.ndarray:
    """:func:`_state_sequence` by chunks of ``chunk`` frames; ``lifted`` is ``A^chunk``."""
    n_frames, n_states = forcing.shape
    n_chunks = -(-n_frames // chunk)
    padded = np.zeros((n_chunks * chunk, n_states))
    padded[:n_frames] = forcing  # zero forcing after the end changes no frame that is returned
    steps = np.ascontiguousarray(padded.reshape(n_chunks, chunk, n_states).transpose(1, 0, 2))  # (chunk, n_chunks, n)
    transposed = np.ascontiguousarray(A.T)
    ends = np.zeros((n_chunks, n_states))  # each chunk's state after its own forcing, from a zero start
    for step in steps:
        ends = ends @ transposed + step
    current = _stepped_state_sequence(lifted, ends, x0)  # (n_chunks, n) the chunks' first states
    states = np.empty((chunk, n_chunks, n_states))
    for k, step in enumerate(steps):
        states[k] = current
        current = current @ transposed + step
    return states.transpose(1, 0, 2).reshape(-1, n_states)[:n_frames]


def combine_blocks(systems, output_indices, input_indices, n_outputs: int, n_inputs: int) -> LDS:
    """Block-diagonal combination of per-block systems into one system on the full pose vector.

    Parameters
    ----------
    systems : sequence of LDS, (n_blocks,)
    output_indices : sequence of int arrays, (n_blocks,)
        Columns of the full output each block produces, in the block's output order.
        Every full output column is produced by exactly one block.
    input_indices : sequence of int arrays, (n_blocks,)
        Columns of the full input each block reads, in the block's input order.
        Blocks may share input columns (for example a 1-channel input read by all).
    n_outputs, n_inputs : int
        Size of the full output and input vectors.

    Returns
    -------
    LDS
        ``A = diag(A_1, ..., A_k)``; ``C`` and ``D`` rows scattered to the blocks' output
        columns, ``B`` and ``D`` columns gathered from their input columns; ``x0`` the
        concatenated initial states. ``simulate(u)[:, output_indices[k]]`` equals
        ``systems[k].simulate(u[:, input_indices[k]])``.

    Raises
    ------
    ValueError
        Mismatched lengths or shapes, output columns covered twice or not at all, index
        out of range, different dt, or blocks that share an input column with different
        input offsets.
    """
    systems = tuple(systems)
    outputs = [np.asarray(i, dtype=np.intp).ravel() for i in output_indices]
    inputs = [np.asarray(i, dtype=np.intp).ravel() for i in input_indices]
    if not systems or not (len(systems) == len(outputs) == len(inputs)):
        raise ValueError(f"combine_blocks: {len(systems)} systems, {len(outputs)} output index arrays and "
                         f"{len(inputs)} input index arrays; need the same non-zero number of each")
    _check_block_indices(systems, outputs, inputs, n_outputs, n_inputs)
    n_states = sum(s.n_states for s in systems)
    A, B = np.zeros((n_states, n_states)), np.zeros((n_states, n_inputs))
    C, D = np.zeros((n_outputs, n_states)), np.zeros((n_outputs, n_inputs))
    output_offset, input_offset = np.zeros(n_outputs), np.zeros(n_inputs)
    start = 0
    for system, rows, columns in zip(systems, outputs, inputs):
        states = slice(start, start + system.n_states)
        A[states, states] = system.A
        B[states, columns] = system.B
        C[rows, states] = system.C
        D[np.ix_(rows, columns)] = system.D
        output_offset[rows] = system.output_offset
        input_offset[columns] = system.input_offset
        start += system.n_states
    diagnostics = {"blocks": [s.diagnostics for s in systems],
                   "output_indices": [o.tolist() for o in outputs], "input_indices": [i.tolist() for i in inputs]}
    return LDS(A, B, C, D, np.concatenate([s.x0 for s in systems]), output_offset, input_offset,
               systems[0].dt, diagnostics)


def _check_block_indices(systems, outputs, inputs, n_outputs, n_inputs) -> None:
    covered = np.zeros(n_outputs, dtype=np.intp)
    offsets = np.full(n_inputs, np.nan)
    for k, (system, rows, columns) in enumerate(zip(systems, outputs, inputs)):
        if not isinstance(system, LDS):
            raise ValueError(f"combine_blocks: block {k} is {type(system).__name__}, expected LDS")
        if rows.shape != (system.n_outputs,) or columns.shape != (system.n_inputs,):
            raise ValueError(f"combine_blocks: block {k} has {system.n_outputs} outputs and {system.n_inputs} "
                             f"inputs but {rows.size} output and {columns.size} input indices")
        for what, index, size in (("output", rows, n_outputs), ("input", columns, n_inputs)):
            if index.size and (index.min() < 0 or index.max() >= size):
                raise ValueError(f"combine_blocks: block {k} {what} index out of range 0..{size - 1}: {index.tolist()}")
        if system.dt != systems[0].dt:
            raise ValueError(f"combine_blocks: block {k} has dt {system.dt}, block 0 has {systems[0].dt}")
        shared = columns[~np.isnan(offsets[columns])]
        known = offsets[shared]
        mine = system.input_offset[~np.isnan(offsets[columns])]
        if not np.allclose(known, mine, rtol=1e-9, atol=1e-12):
            raise ValueError(f"combine_blocks: block {k} shares input columns {shared.tolist()} with an earlier "
                             f"block but has a different input offset there")
        offsets[columns] = system.input_offset
        np.add.at(covered, rows, 1)
    if (covered != 1).any():
        twice, missing = np.flatnonzero(covered > 1), np.flatnonzero(covered == 0)
        raise ValueError(f"combine_blocks: every output column must come from exactly one block; "
                         f"covered twice: {twice.tolist()}, not covered: {missing.tolist()}")


def save(lds: LDS, path) -> None:
    """Write ``lds`` as plain data: ``.npz`` (numeric arrays + JSON text, no pickle) or ``.json``."""
    path = Path(path)
    diagnostics = json.dumps(lds.diagnostics, default=_json_default, allow_nan=False)
    if path.suffix == ".npz":
        arrays = {name: getattr(lds, name) for name in _MATRIX_NAMES}
        with open(path, "wb") as stream:
            np.savez(stream, format=np.array(FILE_FORMAT), version=np.array(FILE_VERSION), dt=np.array(lds.dt),
                     diagnostics=np.array(diagnostics), **arrays)
    elif path.suffix == ".json":
        with open(path, "w", encoding="utf-8") as stream:
            json.dump(to_document(lds), stream)
    else:
        raise ValueError(f"cannot save an LDS as '{path.name}': the suffix must be one of {FILE_SUFFIXES}")


def load(path) -> LDS:
    """Read an LDS written by :func:`save`; never executes code (npz read with allow_pickle=False)."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as archive:
            document = {name: archive[name] for name in archive.files}
        _check_document(path, document, ("format", "version", "dt", "diagnostics") + _MATRIX_NAMES)
        header = (str(document["format"]), int(document["version"]))
        arrays = {name: document[name] for name in _MATRIX_NAMES}
        dt, diagnostics = float(document["dt"]), json.loads(str(document["diagnostics"]))
    elif path.suffix == ".json":
        with open(path, encoding="utf-8") as stream:
            return from_document(json.load(stream), path.name)
    else:
        raise ValueError(f"cannot load an LDS from '{path.name}': the suffix must be one of {FILE_SUFFIXES}")
    if header != (FILE_FORMAT, FILE_VERSION):
        raise ValueError(f"'{path.name}' is not a {FILE_FORMAT} version {FILE_VERSION} file (found {header})")
    return LDS(dt=dt, diagnostics=diagnostics, **arrays)


def to_document(lds: LDS) -> dict:
    """The JSON form of ``lds`` (plain lists and numbers), as :func:`save` writes it to ``.json``."""
    diagnostics = json.dumps(lds.diagnostics, default=_json_default, allow_nan=False)
    document = {"format": FILE_FORMAT, "version": FILE_VERSION, "dt": lds.dt, "diagnostics": json.loads(diagnostics)}
    document.update({name: {"shape": list(getattr(lds, name).shape), "data": getattr(lds, name).ravel().tolist()}
                     for name in _MATRIX_NAMES})
    return document


def from_document(document, source: str) -> LDS:
    """The LDS of a :func:`to_document` dict; ValueError naming ``source`` (e.g. the file) when malformed."""
    label = Path(source)
    _check_document(label, document, ("format", "version", "dt", "diagnostics") + _MATRIX_NAMES)
    header = (document["format"], document["version"])
    if header != (FILE_FORMAT, FILE_VERSION):
        raise ValueError(f"'{label.name}' is not a {FILE_FORMAT} version {FILE_VERSION} file (found {header})")
    arrays = {name: _array_from_json(label, name, document[name]) for name in _MATRIX_NAMES}
    if not isinstance(document["dt"], (int, float)) or not isinstance(document["diagnostics"], dict):
        raise ValueError(f"'{label.name}': dt must be a number and diagnostics an object")
    return LDS(dt=float(document["dt"]), diagnostics=document["diagnostics"], **arrays)


def _check_document(path, document, keys) -> None:
    if not isinstance(document, dict):
        raise ValueError(f"'{path.name}' does not hold an LDS document")
    missing = [key for key in keys if key not in document]
    if missing:
        raise ValueError(f"'{path.name}' is not an LDS file: missing {missing}")


def _array_from_json(path, name, entry) -> np.ndarray:
    if not (isinstance(entry, dict) and "shape" in entry and "data" in entry):
        raise ValueError(f"'{path.name}': entry {name} must be an object with 'shape' and 'data'")
    try:
        data = np.asarray(entry["data"], dtype=np.float64)
        shape = tuple(int(s) for s in entry["shape"])
    except (TypeError, ValueError):
        raise ValueError(f"'{path.name}': entry {name} must hold numbers") from None
    if data.size != int(np.prod(shape)):
        raise ValueError(f"'{path.name}': entry {name} has {data.size} values for shape {shape}")
    return data.reshape(shape)


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"diagnostics value of type {type(value).__name__} is not plain data")


def _real_array(name: str, value) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise ValueError(f"LDS: {name} has dtype {array.dtype}, expected a real number type")
    array = np.array(array, dtype=np.float64)
    if not np.isfinite(array).all():
        raise ValueError(f"LDS: {name} contains NaN or inf at index {tuple(np.argwhere(~np.isfinite(array))[0])}")
    check_magnitude(array, f"LDS: {name}")
    return array


def _matrix(name: str, value, n_columns: int) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise ValueError(f"{name} has dtype {array.dtype}, expected a real number type")
    if array.ndim == 1 and n_columns == 1:
        array = array[:, None]
    if array.ndim != 2 or array.shape[1] != n_columns:
        raise ValueError(f"{name} has shape {array.shape}, expected (n_frames, {n_columns})")
    array = array.astype(np.float64)
    if not np.isfinite(array).all():
        frame, column = np.argwhere(~np.isfinite(array))[0]
        raise ValueError(f"{name} is {array[frame, column]} at frame {frame}, channel {column}")
    check_magnitude(array, name)
    return array


def _vector(name: str, value, size: int) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (size,):
        raise ValueError(f"{name} has shape {array.shape}, expected ({size},)")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains NaN or inf")
    return array

