"""Balance math (paper eqs. 8-12) against closed-form cases."""
import numpy as np
import pytest

from tumbler_app import balance


def test_com_is_mass_weighted_mean():
    pos = np.array([[[0.0, 0, 0], [1.0, 0, 0]], [[0, 0, 1.0], [0, 0, 3.0]]])
    mass = np.array([1.0, 3.0])
    np.testing.assert_allclose(balance.center_of_mass(pos, mass), [[0.75, 0, 0], [0, 0, 2.5]])


def test_cop_weights_contacts_by_normal_force():
    pts = np.array([[[0.0, 0, 0], [0.4, 0.2, 0]]])
    np.testing.assert_allclose(balance.center_of_pressure(pts, np.array([[10.0, 10.0]])), [[0.2, 0.1, 0]])
    np.testing.assert_allclose(balance.center_of_pressure(pts, np.array([[30.0, 10.0]])), [[0.1, 0.05, 0]])
    # a single loaded foot is the CoP; negative (pulling) forces count as zero
    np.testing.assert_allclose(balance.center_of_pressure(pts, np.array([[0.0, 5.0]])), [[0.4, 0.2, 0]])
    np.testing.assert_allclose(balance.center_of_pressure(pts, np.array([[-3.0, 5.0]])), [[0.4, 0.2, 0]])


def test_cop_without_contact_is_undefined_or_fallback():
    pts = np.zeros((2, 4, 3))
    f = np.zeros((2, 4))
    assert np.isnan(balance.center_of_pressure(pts, f)).all()
    fb = np.array([[1.0, 2, 0], [3, 4, 0]])
    np.testing.assert_allclose(balance.center_of_pressure(pts, f, fallback=fb), fb)


def test_vhip_angle_closed_form():
    c = np.array([[0, 0, 1.0], [1.0, 0, 1.0], [0, 0.5, 0.5 * np.sqrt(3)], [1.0, 0, 0]])
    np.testing.assert_allclose(balance.vhip_angle(c), [0, np.pi / 4, np.pi / 6, np.pi / 2], atol=1e-12)


def test_vhip_angular_acceleration_closed_form():
    # L = 0.5 m, theta = 30 deg: -(9.81 / 0.5) * 0.5 = -9.81
    np.testing.assert_allclose(balance.vhip_angular_acceleration(np.array([np.pi / 6]), np.array([0.5])), [-9.81])
    assert balance.vhip_angular_acceleration(np.array([0.0]), np.array([0.3]))[0] == 0.0


def test_cart_table_handle_is_horizontal_offset():
    c = np.array([[0.3, 0.4, 1.0], [0, 0, 0.5], [0.6, -0.8, 0.2]])
    np.testing.assert_allclose(balance.cart_table_handle(c), [0.5, 0.0, 1.0], atol=1e-12)
    # eq. 12 literally: sqrt(L^2 - h^2)
    L = np.linalg.norm(c, axis=1)
    np.testing.assert_allclose(balance.cart_table_handle(c), np.sqrt(L ** 2 - c[:, 2] ** 2))


def test_frames_round_trip():
    a = np.pi / 3
    rot = np.array([[[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]])
    v = np.array([[1.0, 0, 0]])
    np.testing.assert_allclose(balance.base_to_world(v, rot), [[np.cos(a), np.sin(a), 0]])
    np.testing.assert_allclose(balance.world_to_base(balance.base_to_world(v, rot), rot), v, atol=1e-12)


@pytest.mark.parametrize("shape", [(5,), (2, 3)])
def test_batched_shapes(shape):
    c = np.random.default_rng(0).normal(size=shape + (3,))
    assert balance.vhip_angle(c).shape == shape
    assert balance.cart_table_handle(c).shape == shape
