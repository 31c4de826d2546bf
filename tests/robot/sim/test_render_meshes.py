"""Mesh builders: tubes and boxes are closed, outward-wound, with unit vertex normals."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from robot.sim import meshes


def _check_closed_outward(mesh: meshes.Mesh, volume: float) -> None:
    tm = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(mesh.vertices.astype(float)),
        o3d.utility.Vector3iVector(mesh.triangles.astype(np.int32)),
    )
    tm.merge_close_vertices(1e-9)
    assert tm.is_edge_manifold() and tm.is_watertight()
    assert tm.get_volume() == pytest.approx(volume, rel=0.03)
    # signed volume > 0 <=> triangles wound counter-clockwise seen from outside
    v = mesh.vertices.astype(float)[mesh.triangles.astype(int)]
    signed = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6
    assert signed == pytest.approx(volume, rel=0.03)
    assert np.allclose(np.linalg.norm(mesh.vertex_normals, axis=1), 1.0, atol=1e-5)


def test_tube_is_a_closed_outward_cylinder():
    line = np.column_stack([np.linspace(0, 0.1, 101), np.zeros(101), np.full(101, 0.004)])
    tube = meshes.tube(line, 0.004, np.array([0.0, 0.0, 1.0]), sides=32)
    _check_closed_outward(tube, np.pi * 0.004**2 * 0.1)
    # side normals point away from the axis
    side = tube.vertices[:-2] - np.repeat(line, 32, axis=0)
    assert np.all(np.einsum("ij,ij->i", side, tube.vertex_normals[:-2]) > 0)


def test_box_is_closed_and_outward():
    T = np.eye(4)
    T[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    T[:3, 3] = [0.4, 0.1, 0.2]
    box = meshes.box(T, [0.05, 0.04, 0.03])
    _check_closed_outward(box, 0.05 * 0.04 * 0.03)
    centre_to_vertex = box.vertices - T[:3, 3]
    assert np.all(np.einsum("ij,ij->i", centre_to_vertex, box.vertex_normals) > 0)
