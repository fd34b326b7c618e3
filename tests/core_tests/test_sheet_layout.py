"""Geometry of the comparison sheet without Blender: stick meshes, views, framing and cell layout."""

import numpy as np
import pytest

from core import sheet_layout as geometry


def box(centre, size):
    """(8, 3) corners of an axis-aligned box."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    return np.asarray(centre, dtype=float) + 0.5 * signs * np.asarray(size, dtype=float)


def test_unit_cylinder_and_sphere_are_closed_where_they_should_be():
    vertices, faces = geometry.cylinder()
    assert vertices.shape == (2 * geometry.SIDES, 3) and faces.shape == (2 * geometry.SIDES, 3)
    np.testing.assert_allclose(np.hypot(vertices[:, 0], vertices[:, 2]), 1.0)
    assert set(np.unique(vertices[:, 1])) == {0.0, 1.0}
    vertices, faces = geometry.sphere()
    np.testing.assert_allclose(np.linalg.norm(vertices, axis=1), 1.0)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()  # every edge shared by two triangles: a closed surface


def test_stick_mesh_follows_each_bone_and_keeps_short_bones_thin():
    along_x = np.eye(4)
    along_x[:3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1]]  # bone Y -> armature X
    along_x[:3, 3] = (1.0, 2.0, 3.0)
    matrices = np.stack([np.eye(4), along_x])
    vertices, triangles, owners = geometry.stick_mesh(matrices, [2.0, 0.1], radius=0.2)
    per_bone = len(vertices) // 2
    assert triangles.max() == len(vertices) - 1 and (np.bincount(owners) == per_bone).all()
    first, second = vertices[owners == 0], vertices[owners == 1]
    stick = first[:2 * geometry.SIDES]
    np.testing.assert_allclose(np.hypot(stick[:, 0], stick[:, 2]), 0.2)
    np.testing.assert_allclose(sorted(set(np.round(stick[:, 1], 9))), [0.0, 2.0])
    short_stick = second[:2 * geometry.SIDES] - (1.0, 2.0, 3.0)
    np.testing.assert_allclose(np.hypot(short_stick[:, 1], short_stick[:, 2]), 0.35 * 0.1)  # thinner
    np.testing.assert_allclose(sorted(set(np.round(short_stick[:, 0], 9))), [0.0, 0.1])


def test_sampled_frames_and_bad_steps():
    assert geometry.sampled_frames(1, 10, 4) == [1, 5, 9]
    assert geometry.sampled_frames(0.6, 3.4, 1) == [1, 2, 3]
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="every must be a positive whole number"):
            geometry.sampled_frames(1, 10, bad)
    with pytest.raises(ValueError, match="frame range 5-4 is empty"):
        geometry.sampled_frames(5, 4, 1)
    with pytest.raises(ValueError, match="at least 16 x 16 px"):
        geometry.check_cell((15, 100))


def test_views_are_horizontal_right_handed_and_refuse_vertical():
    view = geometry.view_along((0.0, 1.0, 5.0))
    np.testing.assert_allclose(view.forward, (0.0, 1.0, 0.0))
    np.testing.assert_allclose(view.basis().T @ view.basis(), np.eye(3), atol=1e-12)
    assert np.linalg.det(view.basis()) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="is vertical"):
        geometry.view_along((0.0, 0.0, -1.0))
    walking_y = [[box((0, y, 1), (0.4, 0.4, 2)) for y in (0.0, 1.0, 2.0)]]
    np.testing.assert_allclose(geometry.side_view(walking_y).right, (0.0, 1.0, 0.0))  # travel goes right
    standing = [[box((0, 0.01 * k, 1), (0.4, 0.4, 2)) for k in range(3)]]
    np.testing.assert_allclose(geometry.side_view(standing).forward, (-1.0, 0.0, 0.0))


def test_framing_centres_each_cell_and_one_scale_fits_the_largest():
    view = geometry.view_along((-1.0, 0.0, 0.0))
    rows = [[box((0, 5.0 * c, 1), (0.5, 0.5, 2)) for c in range(3)],
            [box((3, 5.0 * c, 1.5), (0.5, 0.5, 3)) for c in range(3)]]
    framing = geometry.framing(rows, view, (100, 200))
    for r, row in enumerate(rows):
        for c, corners in enumerate(row):
            np.testing.assert_allclose(framing.centres[r, c], corners.mean(axis=0))
    assert framing.height == pytest.approx(geometry.MARGIN * 3.0)  # the tallest row decides
    wide = geometry.framing([[box((0, 0, 1), (0.5, 4.0, 1))]], view, (100, 200))
    assert wide.height == pytest.approx(geometry.MARGIN * 4.0 * 2)  # width bounds in a tall cell


def test_layout_maps_cell_centres_to_world_and_back():
    view = geometry.view_along((-1.0, 0.0, 0.0))
    layout = geometry.Layout(cell=(100, 200), n_rows=2, n_columns=3, label_width=100, strip=20,
                             units_per_px=0.01)
    assert layout.size == (400, 420)
    np.testing.assert_allclose(layout.world(200, 210, view), 0.0)  # the centre is the origin
    x, y = layout.cell_centre(1, 2)
    assert (x, y) == (350.0, 320.0)
    point = layout.world(x, y, view)
    assert point @ view.right == pytest.approx(1.5) and point @ view.up == pytest.approx(-1.1)


def test_the_title_strip_comes_above_the_frame_numbers():
    view = geometry.view_along((-1.0, 0.0, 0.0))
    layout = geometry.Layout(cell=(100, 200), n_rows=2, n_columns=3, label_width=100, strip=20,
                             units_per_px=0.01, title=30)
    assert layout.size == (400, 450) and layout.top == 50
    assert layout.cell_centre(0, 0) == (150.0, 150.0)
    np.testing.assert_allclose(layout.world(200, 225, view), 0.0)


def test_blank_cells_are_not_framed():
    view = geometry.view_along((-1.0, 0.0, 0.0))
    blank = np.empty((0, 3))
    rows = [[box((0, 0, 1), (0.5, 0.5, 2)), box((0, 5, 1), (0.5, 0.5, 2))],
            [box((0, 0, 1), (0.5, 0.5, 4)), blank]]  # a generated clip that ends early, say
    framing = geometry.framing(rows, view, (100, 200))
    assert framing.height == pytest.approx(geometry.MARGIN * 4.0)
    np.testing.assert_allclose(framing.centres[1, 1], 0.0)
    assert np.isfinite(geometry.side_view(rows).forward).all()


def test_errors_fall_into_classes_with_a_colour_and_a_label_each():
    edges = geometry.ERROR_EDGES_DEG
    classes = geometry.error_classes([0.0, 0.99, 1.0, edges[-1] - 1e-9, edges[-1], 500.0, np.nan])
    assert classes.tolist() == [0, 0, 1, len(edges) - 2, len(edges) - 1, len(edges) - 1, 0]
    colors = geometry.error_colors()
    assert colors.shape == (len(edges), 4) and (colors[:, 3] == 1).all()
    np.testing.assert_allclose(colors[0], geometry.FIGURE_COLOR)  # a bone without error looks like the original
    assert colors[-1, 0] > colors[-1, 2]  # the worst class is red
    assert geometry.error_legend()[0] == "0" and geometry.error_legend()[-1] == f"{edges[-1]:g}+"


def test_bone_errors_are_geodesic_angles_on_the_frames_both_clips_have():
    from core.motion import Channel, Motion

    channels = tuple(Channel(bone, "rotation_euler", i) for bone in ("hip", "knee") for i in range(3))
    values = np.zeros((10, 6))
    values[:, 0] = np.linspace(0, 1, 10)
    original = Motion("original", values, channels, frame_start=1)
    turned = values[2:].copy()
    turned[:, 3] += np.radians(10.0)  # the knee 10 degrees off about X
    turned[:, 0] += 2 * np.pi  # a whole turn of the hip is no error
    result = Motion("result", turned, channels, frame_start=3)
    errors = geometry.bone_errors(original, result)
    assert errors.frame_start == 3 and errors.bones == ("hip", "knee") and errors.degrees.shape == (8, 2)
    np.testing.assert_allclose(errors.degrees[:, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(errors.degrees[:, 1], 10.0)
    assert errors.at(3) == pytest.approx({"hip": 0.0, "knee": 10.0}, abs=1e-6) and errors.at(2) == {}
    with pytest.raises(ValueError, match="share no frame"):
        geometry.bone_errors(original, Motion("late", values, channels, frame_start=20))


def test_the_title_names_group_clip_and_evaluations():
    assert geometry.title("CMU walks", "06_01", ["reconstruction", "generation", "reconstruction"]) == \
        "CMU walks: clip 06_01 · reconstruction (in-sample) · generation (held-out performer)"
    assert geometry.title("g", "c", ["generation"], note="file frames from 2") == \
        "g: clip c · generation (held-out performer) · file frames from 2"
