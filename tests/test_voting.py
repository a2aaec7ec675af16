"""Top-K voxel voting: consensus, the full-table rule, instance association."""

import numpy as np
import pytest

from roboseg.mapping.voting import BACKGROUND_ID, NO_LABEL, VoxelVotes, pack_voxels, unpack_voxels

VOXEL = 0.003


def _patch(centre, half=0.015, step=0.001):
    """Surface points of a flat square patch (m) centred at ``centre`` in the z = centre plane."""
    g = np.arange(-half, half + 1e-9, step)
    x, y = np.meshgrid(g, g)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)]) + np.asarray(centre)


def test_pack_round_trip():
    c = np.array([[0, 0, 0], [-5, 7, 123], [1000, -1000, 3]])
    np.testing.assert_array_equal(unpack_voxels(pack_voxels(c)), c)
    with pytest.raises(ValueError, match="too far"):
        pack_voxels(np.array([[1 << 21, 0, 0]]))


def test_consistent_part_beats_minority_flicker():
    v = VoxelVotes(VOXEL, top_k=3)
    keys = v.voxel_keys(_patch([0.4, 0.1, 0.05]))
    ids = []
    for kf in range(10):
        part = "mug body" if kf not in (3, 7) else "mug handle"  # flicker in 2 of 10 keyframes
        ids += v.vote_masks([(part, keys)], keyframe=kf)
    body = [i for i in ids if v.instances[i].part == "mug body"]
    assert len(set(body)) == 1  # one instance across views
    win, cnt = v.winners(keys)
    assert (win == body[0]).all() and (cnt == 8).all()
    assert v.instances[body[0]].votes == 8 * len(keys)


def test_last_label_wins_with_k1():
    v = VoxelVotes(VOXEL, top_k=1)
    keys = v.voxel_keys(_patch([0.4, 0.1, 0.05]))
    for kf in range(9):
        v.vote_masks([("mug body", keys)], keyframe=kf)
    (handle,) = v.vote_masks([("mug handle", keys)], keyframe=9)
    win, cnt = v.winners(keys)
    assert (win == handle).all() and (cnt == 1).all()  # one flicker erased nine consistent votes


def test_full_table_rule():
    v = VoxelVotes(VOXEL, top_k=3)
    key = v.voxel_keys(np.array([[0.1, 0.2, 0.3]]))
    a, b, c, d = (v.new_instance(p) for p in ("a", "b", "c", "d"))
    for iid, n in ((a, 5), (b, 2), (c, 3)):
        for _ in range(n):
            v.add_votes(key, iid)
    ids, counts, found = v.table(key)
    assert found[0] and dict(zip(ids[0], counts[0])) == {a: 5, b: 2, c: 3}
    v.add_votes(key, d)  # full: replaces the weakest non-winner (b: 2) and starts at 1
    ids, counts, _ = v.table(key)
    assert dict(zip(ids[0], counts[0])) == {a: 5, d: 1, c: 3}
    v.add_votes(key, b)  # b returns with its old votes forgotten: replaces d (weakest), count 1
    ids, counts, _ = v.table(key)
    assert dict(zip(ids[0], counts[0])) == {a: 5, b: 1, c: 3}
    # All equal: the winner (lowest slot index among ties) is never the one evicted.
    w = VoxelVotes(VOXEL, top_k=2)
    k2 = w.voxel_keys(np.array([[0.0, 0.0, 0.0]]))
    x, y, z = (w.new_instance(p) for p in "xyz")
    w.add_votes(k2, x)
    w.add_votes(k2, y)
    w.add_votes(k2, z)
    ids, counts, _ = w.table(k2)
    assert list(ids[0]) == [x, z] and list(counts[0]) == [1, 1]
    assert w.winners(k2)[0][0] == x


def test_two_separated_same_part_masks_are_two_instances():
    v = VoxelVotes(VOXEL, top_k=3)
    left = v.voxel_keys(_patch([0.3, 0.1, 0.08]))
    right = v.voxel_keys(_patch([0.5, 0.1, 0.08]))
    for kf in range(6):
        masks = [("pot handle", left), ("pot handle", right)] if kf % 2 == 0 else [("pot handle", right)]
        v.vote_masks(masks, keyframe=kf)
    handles = [i for i, inst in v.instances.items() if inst.part == "pot handle"]
    assert len(handles) == 2
    wl, _ = v.winners(left)
    wr, _ = v.winners(right)
    assert len(set(wl)) == 1 and len(set(wr)) == 1 and wl[0] != wr[0]


def test_one_part_seen_from_many_views_stays_one_instance():
    """Each view sees a shifted window of a long part; consecutive windows overlap by half."""
    v = VoxelVotes(VOXEL, top_k=3)
    full = _patch([0.4, 0.1, 0.05], half=0.06)
    ids = set()
    for kf, x0 in enumerate(np.arange(0.34, 0.46, 0.01)):
        window = full[(full[:, 0] >= x0) & (full[:, 0] < x0 + 0.02)]
        ids |= set(v.vote_masks([("knife blade", v.voxel_keys(window))], keyframe=kf))
    assert len(ids) == 1
    assert v.voxel_counts()[ids.pop()] == len(v)


def test_one_vote_per_voxel_per_keyframe():
    v = VoxelVotes(VOXEL, top_k=3)
    pts = _patch([0.4, 0.1, 0.05])
    keys = v.voxel_keys(pts)
    assert len(keys) < len(pts)  # several points per voxel
    half = keys[: len(keys) // 2]
    (i1, i2) = v.vote_masks([("mug body", keys), ("mug body", keys)], keyframe=0)
    assert i1 != i2  # associated against the map before this keyframe: both new
    v2 = VoxelVotes(VOXEL, top_k=3)
    v2.vote_masks([("mug body", keys)], keyframe=0)
    (j1, j2) = v2.vote_masks([("mug body", keys), ("mug body", half)], keyframe=1)
    assert j1 == j2
    _, cnt = v2.winners(half)
    assert (cnt == 2).all()  # merged: one vote per voxel in keyframe 1


def test_background_and_labels_with_neighbours():
    v = VoxelVotes(VOXEL, top_k=3)
    pts = _patch([0.4, 0.1, 0.05])
    keys = v.voxel_keys(pts)
    bleed = v.voxel_keys(_patch([0.45, 0.1, 0.05], half=0.003))
    for kf in range(4):
        v.vote_masks([("mug body", keys), ("mug handle", bleed)] if kf == 0 else [("mug body", keys)],
                     background_keys=bleed if kf else None, keyframe=kf)
    lab = v.label_points(_patch([0.45, 0.1, 0.05], half=0.003))
    assert (lab == NO_LABEL).all()  # background outvoted the one-off bleed
    body = v.label_points(pts)
    assert len(set(body.tolist())) == 1 and body[0] != NO_LABEL
    # A point two voxels off the voted surface takes the nearest voted voxel's label within the search radius;
    # beyond it, or without a radius, it stays unlabelled; near the bled (background-won) voxels it stays so.
    off = pts[:5] + [0, 0, 2 * VOXEL]
    assert (v.label_points(off, search_radius_m=3 * VOXEL) == body[0]).all()
    assert (v.label_points(off) == NO_LABEL).all()
    assert (v.label_points(pts[:5] + [0, 0, 0.05], search_radius_m=3 * VOXEL) == NO_LABEL).all()
    assert (v.label_points(_patch([0.45, 0.1, 0.05 + 2 * VOXEL], half=0.002),
                           search_radius_m=2.5 * VOXEL) == NO_LABEL).all()
    assert BACKGROUND_ID not in v.instances


def test_small_instances_dropped():
    v = VoxelVotes(VOXEL, top_k=3)
    big = v.voxel_keys(_patch([0.4, 0.1, 0.05]))
    tiny = big[:5]
    (b,) = v.vote_masks([("mug body", big)])
    t = v.new_instance("mug handle")
    for _ in range(3):
        v.add_votes(tiny, t)
    assert v.voxel_counts()[t] == 5
    dropped = v.small_instances(30)
    assert dropped == {t}
    win, _ = v.winners(tiny, exclude=dropped)
    assert (win == b).all()  # the dropped instance's voxels fall back to the next slot
