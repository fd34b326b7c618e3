"""Property-based tests of the file readers (hypothesis): BVH, ASF and AMC bytes give a valid Motion or one line.

Random bytes, and valid files bent the ways real files are: a UTF-8 BOM, CR or CRLF line ends, a NUL,
Unicode joint names, braces moved onto other lines, numbers at the extremes. Whatever comes in, a
reader returns a Motion whose values are finite and within the supported magnitude at a supported
frame rate, or raises a ValueError of one line that names the file; never another exception.
Examples are derandomised, so every run checks the same cases.
"""

import importlib.util
import re
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from core import acclaim, bvh, limits

PROFILE = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FOLDER = Path(tempfile.mkdtemp(prefix="reader_properties_"))
EXTREMES = ("1e308", "-1e308", "1e101", "1e100", "inf", "-inf", "nan", "NaN", "-0", "1e-320", "0x10", "1_0",
            "٣", "²", "+.5", "1e", "--1", "", "9" * 400)


def _cases(name):
    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TINY = _cases("test_bvh").TINY
ACCLAIM = _cases("test_acclaim")
AMC = ACCLAIM.amc_text(ACCLAIM.amc_values())


def outcome(read, path: Path):
    """``read()``'s Motion (checked valid) or None after a one-line ValueError naming ``path``."""
    try:
        motion = read()
    except ValueError as error:
        message = str(error)
        assert "\n" not in message and "\r" not in message, f"more than one line: {message!r}"
        assert path.name in message, f"the file is not named: {message!r}"
        event(f"ValueError: {re.sub(r'[-0-9.e+]+', '#', message.split(': ', 1)[-1])[:60]}")
        return None
    values = np.asarray(motion.values)
    assert values.ndim == 2 and values.shape[0] >= 1 and values.shape[1] == len(motion.channels)
    assert np.isfinite(values).all() and (np.abs(values) <= limits.MAX_MAGNITUDE).all()
    assert limits.MIN_FPS <= motion.fps <= limits.MAX_FPS
    event("a Motion")
    return motion


def _written(name: str, data: bytes) -> Path:
    path = FOLDER / name
    path.write_bytes(data)
    return path


@st.composite
def bent(draw, text: str):
    """``text`` with some lines' words replaced by extremes, a BOM, other line ends, a NUL, or no end."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(0, 3))):
        index = draw(st.integers(0, len(lines) - 1))
        words = lines[index].split()
        if words:
            words[draw(st.integers(0, len(words) - 1))] = draw(st.sampled_from(EXTREMES))
            lines[index] = " ".join(words)
    ending = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    data = ending.join(lines).encode("utf-8")
    if draw(st.booleans()):
        data = b"\xef\xbb\xbf" + data
    if draw(st.integers(0, 9)) == 0:
        position = draw(st.integers(0, len(data)))
        data = data[:position] + b"\0" + data[position:]
    if draw(st.integers(0, 9)) == 0:
        data = data[:draw(st.integers(0, len(data)))]
    return data


names = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="{}"), min_size=1, max_size=8)


@st.composite
def bvh_variants(draw):
    """TINY with Unicode joint names and its braces on their own lines or beside the keyword before them."""
    text = TINY
    for joint in ("Hips", "Spine", "Leg"):
        if draw(st.booleans()):
            text = text.replace(f" {joint}\n", f" {draw(names)}\n", 1)
    lines = text.split("\n")
    joined = []
    for line in lines:
        if line.strip() in ("{", "}") and joined and draw(st.integers(0, 3)) == 0:
            joined[-1] += " " + line.strip()
        else:
            joined.append(line)
    return draw(bent("\n".join(joined)))


@PROFILE
@given(st.binary(max_size=300))
def test_random_bytes_are_a_one_line_error_for_every_reader(data):
    skeleton = acclaim.parse_asf(ACCLAIM.ASF)
    path = _written("random.bvh", data)
    outcome(lambda: bvh.read_bvh(path), path)
    path = _written("random.asf", data)
    outcome(lambda: _asf_motion(path), path)
    path = _written("random.amc", data)
    outcome(lambda: acclaim.to_motion(skeleton, acclaim.parse_amc(path, skeleton), name="random", fps=120.0), path)


@PROFILE
@given(bvh_variants())
def test_bent_bvh_files_give_a_valid_motion_or_one_line(data):
    path = _written("bent.bvh", data)
    motion = outcome(lambda: bvh.read_bvh(path), path)
    if motion is not None and motion.metadata["blender_layout_problem"] is None:
        assert b"\xef\xbb\xbf" not in data[:3]  # a BOM always sends Blender a normalised copy


def _asf_motion(path: Path):
    skeleton = acclaim.parse_asf(path)
    return acclaim.to_motion(skeleton, acclaim.parse_amc(AMC, skeleton, source="motion.amc"), name="m", fps=120.0)


@PROFILE
@given(bent(ACCLAIM.ASF))
def test_bent_asf_files_give_a_valid_motion_or_one_line_naming_the_asf(data):
    path = _written("bent.asf", data)
    outcome(lambda: _asf_motion(path), path)


@PROFILE
@given(bent(AMC))
def test_bent_amc_files_give_a_valid_motion_or_one_line_naming_the_amc(data):
    skeleton = acclaim.parse_asf(ACCLAIM.ASF)
    path = _written("bent.amc", data)
    outcome(lambda: acclaim.to_motion(skeleton, acclaim.parse_amc(path, skeleton), name="bent", fps=120.0), path)
