"""A "follow" pin on a target turned relative to the source by an axis rotation (Z-up vs Y-up)
moves as the transfer carries the deformation: turned the same way.  Before, it moved by the
source vertex's movement in the source's axes (up along the target's -Y, not its +Z)."""

from __future__ import annotations

import numpy as np

from dtviewer.app.playback import PinPositions, TransferSession, map_turn
from dtviewer.app.state import Pin
from dtviewer.core.align import turn_points
from dtviewer.core.meshio import Mesh

#: Y-up onto Z-up: x -> x, y -> z, z -> -y
TURN = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def grid():
    x, y = np.meshgrid(np.linspace(0, 2, 6), np.linspace(0, 1, 5), indexing="ij")
    V = np.stack([x.ravel(), 0.3 * np.sin(3 * x.ravel()) + y.ravel() ** 2, y.ravel()], axis=1)
    F = []
    for i in range(5):
        for j in range(4):
            a, b, c, d = i * 5 + j, (i + 1) * 5 + j, (i + 1) * 5 + j + 1, i * 5 + j + 1
            F += [(a, b, c), (c, d, a)]
    return V, np.array(F)


def test_a_follow_pin_on_a_turned_target_moves_turned():
    V, F = grid()
    source = Mesh(V, F, name="src")
    target = Mesh(V @ TURN.T, F, name="tgt")
    np.testing.assert_array_equal(target.vertices, turn_points(source.vertices, TURN))
    assert np.array_equal(map_turn(source, target, None), TURN)
    pose = V.copy()
    pose[7] += [0.0, 0.25, 0.0]                       # the source vertex 7 goes up (+Y)
    session = TransferSession(source, target, None, pose[None], pins=[Pin(7, "follow")])
    assert np.array_equal(session.transfer.orientation.turn, TURN)
    X = session.pin_positions(pose)
    np.testing.assert_allclose(X[0], target.vertices[7] + [0.0, 0.0, 0.25], rtol=0, atol=1e-12)  # up: +Z
    # the same target in the source's axes: the pin moves as before, +Y
    same = PinPositions([Pin(7, "follow")], source, source, turn=None)
    np.testing.assert_allclose(same(pose)[0], V[7] + [0.0, 0.25, 0.0], rtol=0, atol=1e-12)
