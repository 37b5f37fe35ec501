"""Side-view rendering of the towed cable-body (pygame, Gymnasium classic-control style).

:class:`CableRenderer` draws one frame of the model of ``docs/model.md``: the
aircraft at ``A = (x, y)``, the reeled upper link (aircraft to joint), the 500 m
lower link (joint to payload; for an N-link cable, its ``N - 1`` links with their
joints), the payload, the target on the ground, the ground
itself, an optional trail of past payload positions and a heads-up display (time,
payload-to-target distance, altitude above ground, upper-link length, wind).

World-to-screen mapping (equal x and y scale, ``y`` up on screen): the view frames
the bounding box of the aircraft, the joint, the payload, the ground point below the
aircraft and, while it is within :attr:`CableRenderer.target_view_distance` of the
cable horizontally, the target. The box is padded and never smaller than
:attr:`CableRenderer.min_extent` so that the scale changes smoothly; the ground is
kept at a fixed height near the bottom of the picture and spare height goes to the
sky. A target out of view is shown by an arrow at the screen edge. The HUD lives in a
band of its own at the top, so it never covers the scene.

pygame is imported only when a frame is drawn; without it
:class:`gymnasium.error.DependencyNotInstalled` is raised.
"""
from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from towcable_env.chain import chain_joint_positions, chain_observed_state, check_env_links
from towcable_env.model import DEFAULT_PARAMS, GROUND_HEIGHT, CableParams, joint_position, tip_position
from .validation import real_number

RENDER_MODES = ("human", "rgb_array")

# Colours (RGB).
SKY_TOP = (196, 220, 242)
SKY_BOTTOM = (236, 243, 250)
GROUND_SURFACE = (96, 140, 70)
GROUND_FILL = (150, 124, 92)
GROUND_TICK = (92, 74, 54)
HUD_BACKGROUND = (32, 38, 50)
HUD_LABEL = (160, 172, 190)
HUD_VALUE = (245, 247, 250)
AIRCRAFT = (48, 56, 74)
AIRCRAFT_TRIM = (220, 226, 236)
UPPER_LINK = (232, 128, 28)
LOWER_LINK = (36, 100, 196)
JOINT = (30, 30, 30)
PAYLOAD = (196, 32, 40)
PAYLOAD_LIGHT = (244, 120, 126)
TRAIL = (226, 120, 128)
TARGET = (142, 36, 170)
TEXT_DARK = (40, 44, 52)

# Coordinates passed to gfxdraw must fit a C short.
_COORD_LIMIT = 20000


def _import_pygame():
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
        from pygame import gfxdraw
    except ImportError as error:  # pragma: no cover - depends on the installation
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'pygame is not installed; rendering needs it: run `pip install pygame` '
            '(or `pip install "gymnasium[classic_control]"`)'
        ) from error
    return pygame, gfxdraw


def _nice_step(approximate: float) -> float:
    """The 1-2-5 x 10^k value nearest above ``approximate`` (a tick spacing)."""
    if not approximate > 0:
        return 1.0
    power = 10.0 ** math.floor(math.log10(approximate))
    for factor in (1.0, 2.0, 2.5, 5.0, 10.0):
        if factor * power >= approximate:
            return factor * power
    return 10.0 * power  # pragma: no cover


def _format_length(metres: float) -> str:
    """``"250 m"``, ``"1.5 km"``, ``"12 km"`` (a tick or distance label)."""
    if abs(metres) < 1000.0:
        return f"{metres:.0f} m"
    kilometres = f"{metres / 1000.0:.2f}".rstrip("0").rstrip(".")
    return f"{kilometres} km"


class _View:
    """Equal-scale map from world metres to screen pixels (screen y points down)."""

    def __init__(self, scale: float, world_left: float, world_ground: float, screen_ground: float):
        self.scale = scale
        self.world_left = world_left
        self.world_ground = world_ground
        self.screen_ground = screen_ground

    def __call__(self, x: float, y: float) -> tuple[float, float]:
        sx = (x - self.world_left) * self.scale
        sy = self.screen_ground - (y - self.world_ground) * self.scale
        return (min(max(sx, -_COORD_LIMIT), _COORD_LIMIT), min(max(sy, -_COORD_LIMIT), _COORD_LIMIT))

    def world_x(self, sx: float) -> float:
        return self.world_left + sx / self.scale


class CableRenderer:
    """Draws frames of the towed cable-body, for a window or as RGB arrays.

    Parameters
    ----------
    render_mode:
        ``"human"`` opens a pygame window and paces frames at ``render_fps``;
        ``"rgb_array"`` draws off screen and returns ``(H, W, 3)`` ``uint8`` arrays.
    render_fps:
        frames per second in ``"human"`` mode (the clock's tick).
    screen_size:
        ``(width, height)`` in pixels.
    """

    #: Smallest world extent framed (metres, width and height).
    min_extent = (1600.0, 900.0)
    #: The target joins the framed box while it is this close (m) to the cable horizontally.
    target_view_distance = 4000.0
    #: Height of the HUD band at the top (pixels).
    hud_height = 48
    #: Screen margins around the framed box (pixels): left, right, top, below the ground line.
    margins = (48, 48, 44, 56)

    def __init__(self, render_mode: str, render_fps: int, screen_size=(900, 540)):
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
        render_fps = real_number(render_fps, "render_fps", above=0.0)
        width, height = (int(v) for v in screen_size)
        if width < 200 or height < 150:
            raise ValueError(f"screen_size must be at least (200, 150), got {tuple(screen_size)!r}")
        self.render_mode = render_mode
        self.render_fps = render_fps
        self.screen_size = (width, height)
        self.screen: Any = None
        self.clock: Any = None
        self._fonts: dict[str, Any] | None = None
        self._sky: Any = None
        self._display_open = False

    # ------------------------------------------------------------------ public API

    def render(self, state, target, time, wind, params: CableParams | None = None, tip_trail=None, links: int = 2):
        """Draw one frame.

        ``state``: the 10-state ``(x, y, theta1, theta2, l, xd, yd, ...)`` (SI; only the
        first 7 entries are used, the velocity tilts the aircraft icon), or for ``links >= 3``
        the ``2 links + 6`` entries of :mod:`towcable_env.chain` (every link is drawn); ``target``:
        ``(x, y)`` of the target (m); ``time`` (s); ``wind``: ``(wx, wy)`` (m/s);
        ``params``: the cable parameters (lower-link length); ``tip_trail``: optional
        ``(k, 2)`` array of past payload positions (m).

        Returns the frame as an ``(H, W, 3)`` ``uint8`` array in ``"rgb_array"`` mode,
        ``None`` in ``"human"`` mode.
        """
        links = check_env_links(links)
        state = np.asarray(state, dtype=float).reshape(-1)
        params = params or DEFAULT_PARAMS
        if links > 2:
            if state.shape[0] != 2 * links + 6:
                raise ValueError(f"state must hold the {2 * links + 6} entries of {links} links, got shape "
                                 f"{state.shape}")
            if not np.all(np.isfinite(state)):
                raise ValueError(f"cannot render a non-finite state: {state}")
            points = chain_joint_positions(state, links, params)  # the aircraft, the joints, the tip
            state = chain_observed_state(state, params)  # the HUD's and the icon's entries in the two-link layout
        if state.shape[0] < 5:
            raise ValueError(f"state must hold at least (x, y, theta1, theta2, l), got shape {state.shape}")
        if not np.all(np.isfinite(state[:7])):
            raise ValueError(f"cannot render a non-finite state: {state}")
        target = np.asarray(target, dtype=float).reshape(2)
        wind = np.asarray(wind, dtype=float).reshape(2)
        full_state = np.zeros(10)
        full_state[: min(10, state.shape[0])] = state[:10]
        if links == 2:
            points = np.array([full_state[0:2], joint_position(full_state), tip_position(full_state, params)])

        pygame, gfxdraw = _import_pygame()
        self._ensure_screen(pygame)

        tip = points[-1]
        trail = None
        if tip_trail is not None:
            trail = np.asarray(tip_trail, dtype=float).reshape(-1, 2)
            trail = trail[np.all(np.isfinite(trail), axis=1)]

        view, target_in_view = self._make_view(points, target)
        surface = self.screen
        surface.blit(self._sky, (0, 0))
        self._draw_ground(pygame, gfxdraw, surface, view)
        if target_in_view:
            self._draw_target(pygame, gfxdraw, surface, view, target, tip)
        else:
            self._draw_target_arrow(pygame, gfxdraw, surface, view, target, tip)
        if trail is not None and len(trail) >= 2:
            points = [view(px, py) for px, py in trail]
            pygame.draw.aalines(surface, TRAIL, False, points)
        screen_points = [view(*point) for point in points]
        a, b, c = screen_points[0], screen_points[1], screen_points[-1]
        self._thick_line(pygame, gfxdraw, surface, a, b, 3.0, UPPER_LINK)
        for start, end in zip(screen_points[1:-1], screen_points[2:]):
            self._thick_line(pygame, gfxdraw, surface, start, end, 3.0, LOWER_LINK)
        for point in screen_points[1:-1]:
            self._circle(gfxdraw, surface, point, 3 if len(points) == 3 else 2, JOINT)
        self._circle(gfxdraw, surface, c, 7, PAYLOAD)
        gfxdraw.aacircle(surface, int(round(c[0])), int(round(c[1])), 7, (110, 16, 22))
        flight_path_angle = math.atan2(full_state[6], full_state[5]) if np.hypot(full_state[5], full_state[6]) > 1.0 else 0.0
        self._draw_aircraft(gfxdraw, surface, a, flight_path_angle)
        self._draw_hud(pygame, surface, full_state, tip, target, float(time), wind, view)

        if self.render_mode == "human":
            pygame.event.pump()
            self.clock.tick(self.render_fps)
            pygame.display.flip()
            return None
        return np.transpose(np.array(pygame.surfarray.pixels3d(surface)), axes=(1, 0, 2))

    def close(self) -> None:
        """Close the window (``"human"``) and release pygame."""
        if self.screen is not None:
            import pygame

            if self._display_open:
                pygame.display.quit()
                pygame.quit()
                self._display_open = False
            self.screen = None
            self.clock = None
            self._fonts = None
            self._sky = None

    # ------------------------------------------------------------------ set-up

    def _ensure_screen(self, pygame) -> None:
        if self.screen is None:
            if self.render_mode == "human":
                pygame.display.init()
                pygame.display.set_caption("Towed cable rendezvous")
                self.screen = pygame.display.set_mode(self.screen_size)
                self._display_open = True
            else:
                self.screen = pygame.Surface(self.screen_size)
            self._sky = self._make_sky(pygame)
        if self.clock is None:
            self.clock = pygame.time.Clock()
        # Fonts die with pygame.quit() (another renderer may have closed): renew them.
        if not pygame.font.get_init():
            pygame.font.init()
            self._fonts = None
        if self._fonts is None:
            # SysFont falls back to pygame's bundled font where these are missing.
            faces = "dejavusans,liberationsans,arial,helvetica,freesans"
            self._fonts = {
                "label": pygame.font.SysFont(faces, 11),
                "value": pygame.font.SysFont(faces, 15, bold=True),
                "small": pygame.font.SysFont(faces, 11),
                "tag": pygame.font.SysFont(faces, 12, bold=True),
            }

    def _make_sky(self, pygame):
        width, height = self.screen_size
        sky = pygame.Surface(self.screen_size)
        for row in range(height):
            f = row / max(height - 1, 1)
            colour = tuple(int(round(top + (bottom - top) * f)) for top, bottom in zip(SKY_TOP, SKY_BOTTOM))
            pygame.draw.line(sky, colour, (0, row), (width - 1, row))
        return sky

    # ------------------------------------------------------------------ framing

    def _make_view(self, points, target) -> tuple[_View, bool]:
        """The view of ``points`` (the aircraft, the joints, the tip: ``(k, 2)``) and the ground (and the target)."""
        width, height = self.screen_size
        left, right, top, bottom = self.margins
        xs = [float(point[0]) for point in points]
        ys = [float(point[1]) for point in points] + [GROUND_HEIGHT]
        cable_min, cable_max = min(xs), max(xs)
        gap = max(target[0] - cable_max, cable_min - target[0], 0.0)
        target_in_view = gap <= self.target_view_distance
        if target_in_view:
            xs.append(target[0])
            ys.append(target[1])
        x_min, x_max = min(xs), max(xs)
        y_min, y_max = min(ys), max(ys)
        extent_x = max(x_max - x_min, self.min_extent[0])
        extent_y = max(y_max - y_min, self.min_extent[1])
        available_w = width - left - right
        available_h = height - self.hud_height - top - bottom
        scale = min(available_w / extent_x, available_h / extent_y)
        centre_x = 0.5 * (x_min + x_max)
        world_left = centre_x - 0.5 * width / scale
        # The lowest framed point (the ground, or a payload below it) sits at the bottom margin.
        view = _View(scale, world_left, y_min, height - bottom)
        return view, target_in_view

    # ------------------------------------------------------------------ drawing

    @staticmethod
    def _circle(gfxdraw, surface, centre, radius, colour) -> None:
        x, y = int(round(centre[0])), int(round(centre[1]))
        gfxdraw.aacircle(surface, x, y, radius, colour)
        gfxdraw.filled_circle(surface, x, y, radius, colour)

    @staticmethod
    def _thick_line(pygame, gfxdraw, surface, p0, p1, width, colour) -> None:
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        length = math.hypot(dx, dy)
        if length < 1e-6:
            return
        ox, oy = -dy / length * width / 2.0, dx / length * width / 2.0
        quad = [(p0[0] + ox, p0[1] + oy), (p1[0] + ox, p1[1] + oy), (p1[0] - ox, p1[1] - oy), (p0[0] - ox, p0[1] - oy)]
        gfxdraw.aapolygon(surface, quad, colour)
        gfxdraw.filled_polygon(surface, quad, colour)

    def _draw_ground(self, pygame, gfxdraw, surface, view: _View) -> None:
        width, height = self.screen_size
        ground_y = int(round(view(0.0, GROUND_HEIGHT)[1]))
        if ground_y >= height:
            return
        top = max(ground_y, 0)
        pygame.draw.rect(surface, GROUND_FILL, pygame.Rect(0, top, width, height - top))
        pygame.draw.rect(surface, GROUND_SURFACE, pygame.Rect(0, ground_y, width, 5))
        # Distance ticks along the ground: they show the scale and the motion.
        font = self._fonts["small"]
        step = _nice_step(110.0 / view.scale)
        first = math.ceil(view.world_x(0.0) / step) * step
        x = first
        while x <= view.world_x(width):
            sx = int(round(view(x, GROUND_HEIGHT)[0]))
            pygame.draw.line(surface, GROUND_TICK, (sx, ground_y + 5), (sx, ground_y + 12))
            label = font.render(_format_length(x), True, (246, 238, 224))
            label_x = sx - label.get_width() // 2
            if 0 <= label_x and label_x + label.get_width() <= width:  # no labels cut by the edge
                surface.blit(label, (label_x, ground_y + 15))
            x += step

    def _draw_target(self, pygame, gfxdraw, surface, view: _View, target, tip) -> None:
        tx, ty = view(*target)
        tx, ty = int(round(tx)), int(round(ty))
        # A cross on the ground and a flag above it.
        size = 7
        for sign in (-1, 1):
            self._thick_line(pygame, gfxdraw, surface, (tx - size, ty - size * sign), (tx + size, ty + size * sign), 3.0, TARGET)
        pole_top = ty - 34
        label = self._fonts["tag"].render("target", True, TARGET)
        # Flag and label on the side away from the payload, unless that leaves the screen.
        width = self.screen_size[0]
        side = -1 if view(*tip)[0] > tx else 1
        if side > 0 and tx + 22 + label.get_width() > width - 2:
            side = -1
        elif side < 0 and tx - 22 - label.get_width() < 2:
            side = 1
        pygame.draw.line(surface, TEXT_DARK, (tx, ty), (tx, pole_top), 2)
        flag = [(tx + side, pole_top), (tx + 19 * side, pole_top + 6), (tx + side, pole_top + 12)]
        gfxdraw.aapolygon(surface, flag, TARGET)
        gfxdraw.filled_polygon(surface, flag, TARGET)
        label_x = tx + 22 if side > 0 else tx - 22 - label.get_width()
        surface.blit(label, (label_x, pole_top - 1))

    def _draw_target_arrow(self, pygame, gfxdraw, surface, view: _View, target, tip) -> None:
        width, _ = self.screen_size
        ground_y = view(0.0, GROUND_HEIGHT)[1]
        y = int(round(min(ground_y - 26, self.screen_size[1] - 30)))
        ahead = target[0] > view.world_x(width / 2)
        distance = math.hypot(*(np.asarray(target) - tip))
        label = self._fonts["tag"].render(f"target {_format_length(distance)}", True, TARGET)
        if ahead:
            tipx = width - 10
            arrow = [(tipx, y), (tipx - 14, y - 8), (tipx - 14, y + 8)]
            label_x = tipx - 18 - label.get_width()
        else:
            tipx = 10
            arrow = [(tipx, y), (tipx + 14, y - 8), (tipx + 14, y + 8)]
            label_x = tipx + 18
        gfxdraw.aapolygon(surface, arrow, TARGET)
        gfxdraw.filled_polygon(surface, arrow, TARGET)
        surface.blit(label, (label_x, y - label.get_height() // 2))

    def _draw_aircraft(self, gfxdraw, surface, position, angle: float) -> None:
        """A small side-view aircraft, nose towards +x, tilted by the flight-path angle."""
        # Outline in pixels, nose at +x, y up (flipped to screen below); the tow point is the origin.
        fuselage = [(24, 0), (18, 3), (-14, 3), (-20, 11), (-25, 11), (-22, 1), (-22, -2), (16, -3)]
        wing = [(6, 0), (-6, 0), (-10, -6), (-4, -6)]
        size = 1.2
        cos_a, sin_a = size * math.cos(angle), size * math.sin(angle)

        def place(points):
            return [
                (position[0] + px * cos_a - py * sin_a, position[1] - (px * sin_a + py * cos_a)) for px, py in points
            ]

        body = place(fuselage)
        gfxdraw.aapolygon(surface, body, AIRCRAFT)
        gfxdraw.filled_polygon(surface, body, AIRCRAFT)
        wing_points = place(wing)
        gfxdraw.aapolygon(surface, wing_points, (84, 96, 120))
        gfxdraw.filled_polygon(surface, wing_points, (84, 96, 120))
        window = place([(19, 1), (15, 2), (13, 1)])
        gfxdraw.aapolygon(surface, window, AIRCRAFT_TRIM)

    def _draw_hud(self, pygame, surface, state, tip, target, time: float, wind, view: _View) -> None:
        width, _ = self.screen_size
        pygame.draw.rect(surface, HUD_BACKGROUND, pygame.Rect(0, 0, width, self.hud_height))
        distance = float(np.hypot(*(tip - target)))
        cells = [
            ("time", f"{time:7.2f} s", HUD_LABEL),
            ("payload to target", f"{distance:8.1f} m", PAYLOAD_LIGHT),
            ("altitude above ground", f"{state[1] - GROUND_HEIGHT:7.1f} m", HUD_LABEL),
            ("upper link l", f"{state[4]:7.1f} m", UPPER_LINK),
            ("wind (wx, wy)", f"({wind[0]:+.2f}, {wind[1]:+.2f}) m/s", HUD_LABEL),
        ]
        weights = [0.8, 1.1, 1.15, 0.95, 1.3]
        total = sum(weights)
        x = 0.0
        for (label, value, label_colour), weight in zip(cells, weights):
            cell_width = width * weight / total
            label_surface = self._fonts["label"].render(label, True, label_colour)
            value_surface = self._fonts["value"].render(value.strip(), True, HUD_VALUE)
            surface.blit(label_surface, (int(x + 12), 7))
            surface.blit(value_surface, (int(x + 12), 23))
            x += cell_width
            if x < width - 1:
                pygame.draw.line(surface, (64, 72, 88), (int(x), 8), (int(x), self.hud_height - 8))

