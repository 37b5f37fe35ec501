"""Tests of the pygame side-view renderer (headless: SDL's dummy video driver)."""
import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np
import pytest

pytest.importorskip("pygame")

from towcable_env import model
from towcable_env import rendering
from towcable_env.rendering import CableRenderer

MID_FLIGHT = np.array([1500.0, -600.0, 0.6, 0.4, 700.0, 60.0, -10.0, 0.0, 0.0, 0.0])


@pytest.fixture
def renderer():
    r = CableRenderer("rgb_array", render_fps=30)
    yield r
    r.close()


def _mask(frame, colour):
    return np.all(frame == np.array(colour, dtype=np.uint8), axis=-1)


def _centroid(frame, colour):
    rows, cols = np.nonzero(_mask(frame, colour))
    assert rows.size > 0, f"colour {colour} not in the frame"
    return np.array([cols.mean(), rows.mean()])


def test_rgb_array_shape_and_dtype(renderer):
    frame = renderer.render(model.INITIAL_STATE, model.TARGET_POSITION, 0.0, (0.0, 0.0))
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (540, 900, 3)
    assert frame.dtype == np.uint8


def test_custom_screen_size():
    r = CableRenderer("rgb_array", 30, screen_size=(640, 400))
    try:
        frame = r.render(model.INITIAL_STATE, model.TARGET_POSITION, 0.0, (0.0, 0.0))
        assert frame.shape == (400, 640, 3)
    finally:
        r.close()


def test_frame_is_not_blank_and_shows_every_element(renderer):
    frame = renderer.render(model.INITIAL_STATE, model.TARGET_POSITION, 1.5, (1.0, -2.0))
    colours = np.unique(frame.reshape(-1, 3), axis=0)
    assert len(colours) > 20
    for colour in (rendering.PAYLOAD, rendering.UPPER_LINK, rendering.LOWER_LINK, rendering.TARGET,
                   rendering.GROUND_FILL, rendering.AIRCRAFT, rendering.HUD_BACKGROUND):
        assert _mask(frame, colour).sum() > 5, colour


def test_payload_moves_with_the_state(renderer):
    first = renderer.render(model.INITIAL_STATE, model.TARGET_POSITION, 0.0, (0.0, 0.0))
    second = renderer.render(MID_FLIGHT, model.TARGET_POSITION, 18.0, (0.0, 0.0))
    assert not np.array_equal(first, second)
    assert np.linalg.norm(_centroid(first, rendering.PAYLOAD) - _centroid(second, rendering.PAYLOAD)) > 5.0


def test_equal_scale_and_geometry(renderer):
    """Payload and target land where the equal-scale map puts them (y up on screen)."""
    frame = renderer.render(model.INITIAL_STATE, model.TARGET_POSITION, 0.0, (0.0, 0.0))
    payload = _centroid(frame, rendering.PAYLOAD)
    aircraft_x = _centroid(frame, rendering.UPPER_LINK)[0]
    # The hanging cable is vertical: payload straight below the aircraft.
    assert abs(payload[0] - aircraft_x) < 2.0
    # Target (2000 m ahead, 500 m below the payload) is to the right of and below the payload,
    # and the screen offsets have the world's 4:1 ratio.
    ground_row = np.nonzero(_mask(frame, rendering.GROUND_SURFACE).any(axis=1))[0].min()
    rows, cols = np.nonzero(_mask(frame, rendering.TARGET))
    near_ground = rows >= ground_row - 9  # the cross, not the flag above it
    target_cross = np.array([cols[near_ground].mean(), rows[near_ground].mean()])
    assert abs(target_cross[1] - ground_row) < 2.0  # the target sits on the ground line
    dx, dy = target_cross - payload
    assert dx > 0 and dy > 0
    assert dx / dy == pytest.approx(4.0, rel=0.03)


def test_everything_in_frame_for_various_states(renderer):
    states = [
        model.INITIAL_STATE,
        MID_FLIGHT,
        np.array([2100.0, -1300.0, 0.1, 0.05, 60.0, 65.0, 5.0, 0, 0, 0]),
        np.array([-300.0, 200.0, -0.4, 0.9, 2500.0, 65.0, 0.0, 0, 0, 0]),
    ]
    for state in states:
        frame = renderer.render(state, model.TARGET_POSITION, 3.0, (0.0, 0.0))
        for colour in (rendering.PAYLOAD, rendering.AIRCRAFT, rendering.TARGET):
            assert _mask(frame, colour).sum() > 5, (state, colour)


def test_far_target_is_shown_by_an_arrow(renderer):
    far = np.array([-6000.0, 0.0, 0.0, 0.0, 500.0, 65.0, 0.0, 0, 0, 0])
    frame = renderer.render(far, model.TARGET_POSITION, 0.0, (0.0, 0.0))
    cols = np.nonzero(_mask(frame, rendering.TARGET))[1]
    assert cols.size > 0 and cols.min() > frame.shape[1] * 0.6  # at the right edge, the target is ahead


def test_trail_is_drawn(renderer):
    plain = renderer.render(MID_FLIGHT, model.TARGET_POSITION, 1.0, (0.0, 0.0))
    trail = np.column_stack([np.linspace(0.0, 800.0, 30), np.linspace(-1000.0, -1300.0, 30)])
    with_trail = renderer.render(MID_FLIGHT, model.TARGET_POSITION, 1.0, (0.0, 0.0), tip_trail=trail)
    assert not np.array_equal(plain, with_trail)
    # A trail far out of view or of one point is fine too.
    renderer.render(MID_FLIGHT, model.TARGET_POSITION, 1.0, (0.0, 0.0), tip_trail=trail * 1e6)
    renderer.render(MID_FLIGHT, model.TARGET_POSITION, 1.0, (0.0, 0.0), tip_trail=trail[:1])


def test_hud_changes_with_time_and_wind(renderer):
    a = renderer.render(MID_FLIGHT, model.TARGET_POSITION, 1.0, (0.0, 0.0))
    b = renderer.render(MID_FLIGHT, model.TARGET_POSITION, 2.0, (0.0, 0.0))
    c = renderer.render(MID_FLIGHT, model.TARGET_POSITION, 1.0, (-2.5, 3.75))
    hud = rendering.CableRenderer.hud_height
    assert not np.array_equal(a[:hud], b[:hud])
    assert not np.array_equal(a[:hud], c[:hud])
    assert np.array_equal(a[hud:], b[hud:])


def test_bad_render_mode_raises():
    with pytest.raises(ValueError, match="human.*rgb_array"):
        CableRenderer("ansi", 30)
    with pytest.raises(ValueError, match="render_fps"):
        CableRenderer("rgb_array", 0)


def test_non_finite_state_raises(renderer):
    bad = MID_FLIGHT.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        renderer.render(bad, model.TARGET_POSITION, 0.0, (0.0, 0.0))


def test_human_mode_returns_none_and_closes():
    r = CableRenderer("human", render_fps=1000)
    try:
        assert r.render(model.INITIAL_STATE, model.TARGET_POSITION, 0.0, (0.0, 0.0)) is None
        assert r.render(MID_FLIGHT, model.TARGET_POSITION, 0.1, (0.0, 0.0)) is None
    finally:
        r.close()
    r.close()  # closing twice is harmless


def test_render_after_close_and_after_another_renderer_quit_pygame():
    offscreen = CableRenderer("rgb_array", 30)
    offscreen.render(model.INITIAL_STATE, model.TARGET_POSITION, 0.0, (0.0, 0.0))
    window = CableRenderer("human", 1000)
    window.render(model.INITIAL_STATE, model.TARGET_POSITION, 0.0, (0.0, 0.0))
    window.close()  # pygame.quit(): the other renderer must recover its fonts
    frame = offscreen.render(MID_FLIGHT, model.TARGET_POSITION, 1.0, (0.0, 0.0))
    assert frame.shape == (540, 900, 3)
    offscreen.close()
    frame = offscreen.render(MID_FLIGHT, model.TARGET_POSITION, 1.0, (0.0, 0.0))
    assert frame.shape == (540, 900, 3)
    offscreen.close()
