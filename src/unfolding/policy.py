"""Seed 003's action selector (Fig. 11) as a small state machine over Env actions.

It sees only the robot's view: a depth frame, the camera calibration, the gripper poses and which
grippers are closed, plus per-pixel edge classes from perception. Arm 0 presents the cloth (the
initial position holds a corner in it), arm 1 is the free hand.

  analyse  -> real corner: Grasp it (free hand)      -> spread
              folded forward, corner visible: Grasp the corner
              folded forward, corner hidden: Follow-Edge along the physical edge (the slide ends
                                             at the corner and keeps it pinched) -> spread
                                             (follow.then: look: release, and analyse a new frame)
                                             (follow.outline_share: a slide along the outline with
                                             the other point folded backward is a regrasp instead)
              folded backward: Rotate the presenting hand by rotate_deg
              unknown: Shake
  spread   -> Move the free hand level with the presenting one, across the camera's view, then
              Unfold (pull the two held points apart)
  tension  -> (this project's addition) pull the free hand outward in small steps while the cloth's
              silhouette below the hands still grows from one step to the next (the robot pulls
              the towel taut: a bulging or slack cloth covers less than its flat area)
  verify   -> the spread cloth's silhouette is its own mirror image about the hands' bisector,
              fills its rotated box, no flap hangs outward past a hand (and, with
              verify.min_physical > 0, its outline is hem): done. Otherwise
              release the free hand, shake, and start again (seed 003), trying the other lateral
              point first on the next analysis; after verify.max_rejects rejected spreads the
              restart regrasps instead of shaking.
  regrasp  -> (recover: regrasp, this project's addition) where the paper would Shake a second
              time without a grasp in between (a failed unfold's restart Shake counts): the free
              hand grasps the silhouette's lowest point (the corner diagonal to the held one),
              lifts it level with the presenting hand, the presenting hand releases and leaves
              the view, and the new holder takes the presenting position. The hands swap roles.
              When the silhouette reaches the frame's bottom row, the lowest point may hang out
              of view (a large cloth hung from a corner: c's diagonal corner hangs up to 7 cm below
              the frame), and a grasp at the frame's edge takes the hem above the corner; so the
              presenting hand first lifts the towel by regrasp.lift_m and the frame is looked at
              again (at most regrasp.max_lifts times, and never so high that the hand leaves the
              frame's top).
              In simulation a vertical shake returns a hanging towel to the same rest shape, so
              shaking again repeats the same frames; hanging it from the other corner does not.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from clothsim.camera import backproject, project
from clothsim.env import ACTIONS
from clothsim.states import BACKWARD, FORWARD_HIDDEN, FORWARD_VISIBLE, REAL_CORNER, STATE_NAMES, UNKNOWN
from edgenet.pipeline import z_ee_from

from .corners import analyse, locate, lowest_point, outline, outline_band, silhouette

HOLDER, FREE = 0, 1      # the hands' roles at the initial position; a regrasp swaps them
PRIORITY = (REAL_CORNER, FORWARD_VISIBLE, FORWARD_HIDDEN, BACKWARD, UNKNOWN)
ACTIONABLE = (REAL_CORNER, FORWARD_VISIBLE, FORWARD_HIDDEN)   # patterns that lead to a grasp


@dataclass
class Decision:
    """One step of the policy: the Env action (None = the policy declares the towel unfolded), the
    phase it was taken in, and what it saw (for drawing and for scoring corner classification)."""
    action: dict | None
    name: str
    phase: str
    analysis: dict | None = None      # corners.analyse output (analyse phase only)
    side: str | None = None           # lateral point acted on
    pixels: list = field(default_factory=list)   # image targets (col, row) of the action
    note: str = ""
    checks: dict | None = None        # the after-Unfold check's measured values (verify phase only)


def _action(name: str, arm: int, n_path: int, target=None, path=None, angle: float = 0.0) -> dict:
    a = {"type": ACTIONS.index(name), "arm": arm, "target": np.zeros(3, np.float32),
         "path": np.zeros((n_path, 3), np.float32), "angle": np.array([angle], np.float32)}
    if target is not None:
        a["target"] = np.asarray(target, np.float32)
    if path is not None:
        a["path"] = np.asarray(path, np.float32)
    return a


def metric_area(depth: np.ndarray, K: np.ndarray, mask: np.ndarray) -> float:
    """m^2 that the mask's pixels cover on a plane facing the camera at each pixel's depth."""
    d = np.asarray(depth, float)[mask]
    K = np.asarray(K, float)
    return float((d * d).sum() / (K[0, 0] * K[1, 1]))


def rect_fill(mask: np.ndarray, contour: np.ndarray | None = None) -> float:
    """The silhouette's area over its minimum-area rectangle's (1 for a rectangle)."""
    contour = outline(mask) if contour is None else contour
    box = cv2.contourArea(cv2.boxPoints(cv2.minAreaRect(contour.astype(np.float32))))
    return float(mask.sum() / max(box, 1.0))


def symmetry(mask: np.ndarray, gu, gv) -> float:
    """IoU of the silhouette with its mirror image about the perpendicular bisector of the two
    hands' pixels. A towel held by two adjacent corners hangs as its own mirror image whatever
    its sag, taper or stretch; a hand short of its corner, or a twist, breaks that."""
    g0, g1 = np.array([gu[0], gv[0]], float), np.array([gu[1], gv[1]], float)
    d = g1 - g0
    n = float(np.linalg.norm(d))
    if n < 1.0:
        return 0.0
    d /= n
    mid = (g0 + g1) / 2
    A = np.eye(2) - 2 * np.outer(d, d)          # reflection across the bisector through mid
    M = np.hstack([A, (mid - A @ mid)[:, None]]).astype(np.float64)
    m8 = mask.astype(np.uint8)
    mirror = cv2.warpAffine(m8, M, (mask.shape[1], mask.shape[0]), flags=cv2.INTER_NEAREST) > 0
    union = np.logical_or(mask, mirror).sum()
    return float(np.logical_and(mask, mirror).sum() / union) if union else 0.0


def hands_line(gu, gv, width: int) -> np.ndarray:
    """(width,) image row of the line through the two grippers' pixels (gu, gv) at each column;
    the lower gripper's row everywhere when they share a column."""
    cc = np.arange(width)
    if abs(gu[1] - gu[0]) > 1:
        return gv[0] + (cc - gu[0]) * (gv[1] - gv[0]) / (gu[1] - gu[0])
    return np.full(width, float(np.max(gv)))


def span_symmetry(sym: float, span_m: float, span_ref_m: float | None) -> float:
    """The symmetry a spread with the same hand offset would measure between hands span_ref_m
    apart (None: sym as measured). A hand d metres short of its corner along the hem between the
    hands shifts a strip d wide from one side of the bisector to the other, so 1 - IoU grows
    like 2 d / span: the same 2 cm cost a narrow cloth more IoU than a wide one, while
    success.corner_tol is in metres."""
    if span_ref_m is None:
        return float(sym)
    if isinstance(span_ref_m, bool) or not isinstance(span_ref_m, (int, float)) or not span_ref_m > 0:
        raise ValueError(f"policy.verify.span_ref_m must be null or > 0 m, got {span_ref_m!r}")
    return float(min(max(1.0 - (1.0 - float(sym)) * float(span_m) / float(span_ref_m), 0.0), 1.0))


def overhang_px(mask: np.ndarray, gu, gv, corner_rows: int) -> list[float]:
    """How far (px) the cloth reaches outward past each hand's column within corner_rows below
    it: a hand that holds the hem short of its corner leaves the corner's flap hanging beside it."""
    over = []
    for arm in (0, 1):
        sign = 1.0 if gu[arm] >= gu[1 - arm] else -1.0
        r0 = int(np.ceil(gv[arm]))
        band = mask[max(r0, 0):max(r0 + int(corner_rows), 0)]
        cs = np.nonzero(band.any(0))[0]
        over.append(float(max(sign * (cs - gu[arm]))) if len(cs) else 0.0)
    return over


def read_state(p, min_hidden=None) -> tuple:
    """(state, note) from the corner-state classifier's probabilities p: the most probable state,
    except that a forward-hidden reading below min_hidden (policy.follow.min_p) whose runner-up is
    folded backward is read as backward. That is the classifier's hidden-vs-backward coin toss: a
    Rotate costs one action and shows the other face, while a Follow-Edge on a backward fold slides
    along a hem that does not lead to the corner behind the sheet."""
    p = np.asarray(p, float)
    state = int(np.argmax(p))
    if state == FORWARD_HIDDEN and min_hidden is not None and p[state] < float(min_hidden) \
            and int(np.argsort(p)[-2]) == BACKWARD:
        return BACKWARD, f"; p(forward_hidden) {p[FORWARD_HIDDEN]:.2f} < follow.min_p: read as backward"
    return state, ""


OVERRIDE_STATES = ("folded_backward", "forward_hidden", "unknown")


def override_states(names) -> set:
    """policy.locator.override_states -> the state ids the locator override may overrule (those
    without a corner of their own to grasp); a name outside OVERRIDE_STATES is refused."""
    if isinstance(names, str) or not all(n in OVERRIDE_STATES for n in names or ()):
        raise ValueError(f"policy.locator.override_states must be a list of {', '.join(OVERRIDE_STATES)}, got {names!r}")
    return {STATE_NAMES.index(n) for n in names}


def check_taper(taper) -> None:
    """policy.verify.taper is null or names both of its thresholds (a clear error, not a KeyError
    after the first Unfold)."""
    if taper is not None and not (isinstance(taper, dict) and {"min_fill", "min_symmetry"} <= set(taper)):
        raise ValueError(f"policy.verify.taper must be null or a mapping with min_fill and min_symmetry, "
                         f"got {taper!r}")


def shape_ok(fill: float, sym: float, min_fill: float, min_symmetry: float | None, taper: dict | None) -> bool:
    """policy.verify's shape rule: the silhouette fills its rectangle (min_fill) and is its mirror
    image (min_symmetry, None = not checked); or, for a soft cloth that tapers below the hands and so
    fills its rectangle less, a lower fill with a stricter symmetry (taper, None = no such branch)."""
    check_taper(taper)
    if fill >= float(min_fill) and (min_symmetry is None or sym >= float(min_symmetry)):
        return True
    return bool(taper) and fill >= float(taper["min_fill"]) and sym >= float(taper["min_symmetry"])


def spread_ok(fill: float, sym: float, physical: float, overhang: float, v: dict) -> bool:
    """policy.verify's whole rule on measured values (v: the verify config; overhang: the larger
    of the two hands', px): shared by the policy and the scripts that re-judge recorded steps."""
    lim = v.get("max_overhang_px")
    return (shape_ok(fill, sym, v["min_fill"], v.get("min_symmetry"), v.get("taper"))
            and physical >= float(v["min_physical"]) and (lim is None or overhang <= float(lim)))


def keep_pulling(area: float, last_area: float | None, pulls: int, cfg: dict) -> bool:
    """policy.tension's rule: pull again unless max_pulls were made or the last pull grew the
    area (from last_area to area) by less than min_gain; the first pull is always made."""
    if pulls >= int(cfg["max_pulls"]):
        return False
    return last_area is None or area >= last_area * (1 + float(cfg["min_gain"]))


def outline_share(path, contour_mask: np.ndarray) -> float:
    """Share of a followed path's (col, row) points that lie on the silhouette's outline band."""
    p = np.asarray(path, float).round().astype(int)
    H, W = contour_mask.shape
    c, r = np.clip(p[:, 0], 0, W - 1), np.clip(p[:, 1], 0, H - 1)
    return float(contour_mask[r, c].mean()) if len(p) else 0.0


def resample(points: np.ndarray, n: int) -> np.ndarray:
    """n points evenly spaced by arc length along a polyline."""
    p = np.asarray(points, float)
    if len(p) == 1:
        return np.repeat(p, n, 0)
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    t = np.linspace(0, s[-1], n)
    return np.stack([np.interp(t, s, p[:, k]) for k in range(p.shape[1])], 1)


class FoldingPolicy:
    """state_model: a statenet.CornerStateModel that reads each lateral point's folding pattern
    (policy.pattern: learned); None reads it from the edges as seed 003 does (geometric).
    locator: a statenet.CornerLocatorModel that names the corner to grasp for the patterns in
    policy.locator.states (with the learned pattern); None follows the hem (corners.locate)."""

    def __init__(self, cfg: dict, gamma: float, state_model=None, locator=None):
        self.cfg, self.gamma = cfg, float(gamma)
        check_taper(cfg["verify"].get("taper"))
        rb = cfg["follow"].get("outline_share")
        if rb is not None and not (isinstance(rb, (int, float)) and 0.0 <= float(rb) <= 1.0):
            raise ValueError(f"policy.follow.outline_share must be null or a share in [0, 1], got {rb!r}")
        if cfg["follow"]["outline_instead"] not in ("rotate", "regrasp"):
            raise ValueError(f"policy.follow.outline_instead must be rotate or regrasp, got "
                             f"{cfg['follow']['outline_instead']!r}")
        if cfg["follow"].get("then", "spread") not in ("spread", "look"):
            raise ValueError(f"policy.follow.then must be spread or look, got {cfg['follow']['then']!r}")
        la = cfg["look_again"]["min_p"]
        if la is not None and not (isinstance(la, (int, float)) and 0.0 < float(la) <= 1.0):
            raise ValueError(f"policy.look_again.min_p must be null or a probability in (0, 1], got {la!r}")
        ld = cfg["look_again"].get("rotate_deg")
        if ld is not None and (isinstance(ld, bool) or not isinstance(ld, (int, float)) or not np.isfinite(ld)
                               or not 0 < abs(float(ld)) <= 180):
            raise ValueError(f"policy.look_again.rotate_deg must be null (rotate_deg) or an angle in degrees, "
                             f"0 < |angle| <= 180 (the Env's rotate range), got {ld!r}")
        if cfg["look_again"]["rank"] not in ("confidence", "action"):
            raise ValueError(f"policy.look_again.rank must be confidence or action, got {cfg['look_again']['rank']!r}")
        lc = cfg.get("locator") or {}
        op = lc.get("override_p")
        if op is not None and not (isinstance(op, (int, float)) and 0.0 < float(op) <= 1.0):
            raise ValueError(f"policy.locator.override_p must be null or a probability in (0, 1], got {op!r}")
        self.override_states = override_states(lc.get("override_states", OVERRIDE_STATES))
        span_symmetry(1.0, 1.0, cfg["verify"].get("span_ref_m"))     # a bad span_ref_m fails here, not at the first Unfold
        self.state_model = state_model
        self.locator = locator
        self.reset()

    def reset(self) -> None:
        self.phase = "analyse"
        self.rotations = 0       # Rotates since the last Shake
        self.acted_side = None   # the lateral point of the last grasp / follow-edge
        self.avoid_side = None   # after a failed unfold: try the other lateral point first
        self.misses = 0          # consecutive grasps that found no cloth
        self.shakes = 0          # Shakes since the last grasp or regrasp
        self.rejects = 0         # spreads the after-Unfold check rejected since the last regrasp
        self.lifts = 0           # lifts of the presenting hand in the current regrasp
        self.pulls = 0           # tension pulls since the last Unfold
        self.waits = 0           # Waits in a row for a cloth that was still moving in the frame
        self.looked = False      # (follow.then: look) the last Follow-Edge was released to look again
        self.outline_regrasps = 0  # (follow.outline_instead: regrasp) regrasps made instead of a Follow-Edge
        self.last_area = None    # m^2: the silhouette's area below the hands before the last pull
        self.holder, self.free = HOLDER, FREE
        self.present = None      # the presenting hand's position (where a regrasp puts the new holder)

    # --- geometry ------------------------------------------------------------------------------
    def to_world(self, px, obs, mask, percentile: float | None = None) -> np.ndarray:
        """Image point -> world point: a low percentile of the depth of the cloth pixels around it
        (flying pixels at the silhouette lie behind the cloth; `percentile`, default
        grasp.depth_percentile), pushed into the cloth along the viewing ray by push_in (the
        sensor sees the cloth's front face)."""
        g = self.cfg["grasp"]
        pct = float(g["depth_percentile"] if percentile is None else percentile)
        depth, K, T = obs["depth"], obs["intrinsics"].astype(float), obs["extrinsics"].astype(float)
        c, r = int(px[0]), int(px[1])
        H, W = depth.shape
        w = int(g["depth_window_px"])
        r0, r1, c0, c1 = max(r - w, 0), min(r + w + 1, H), max(c - w, 0), min(c + w + 1, W)
        win, m = depth[r0:r1, c0:c1], mask[r0:r1, c0:c1] & (depth[r0:r1, c0:c1] > 0)
        if m.any():
            z = float(np.percentile(win[m], pct))
        else:
            # off the cloth: the nearest cloth pixel's depth, among those in the depth band
            # Z_EE +- gamma. The silhouette's closing fills in pixels of background depth, metres
            # behind the cloth: one of them aimed a Follow-Edge's extension 3.6 m behind the towel
            z_ee = z_ee_from(obs["extrinsics"], obs["gripper_poses"][self.holder])
            cloth = mask & (depth > 0)
            band = cloth & (np.abs(depth - z_ee) <= self.gamma)
            rr, cc = np.nonzero(band if band.any() else cloth)
            k = int(np.argmin((rr - r) ** 2 + (cc - c) ** 2))
            z = float(depth[rr[k], cc[k]])
        p = backproject(np.array([[c, r]], float), np.array([z]), K, T)[0]
        ray = p - T[:3, 3]
        return p + ray / np.linalg.norm(ray) * float(g["push_in"])

    def inward(self, px, mask, n_px: int):
        """Move an image point n_px toward the cloth's centroid so that it lands on the cloth."""
        rr, cc = np.nonzero(mask)
        d = np.array([cc.mean() - px[0], rr.mean() - px[1]])
        d /= np.linalg.norm(d) + 1e-9
        return (int(round(px[0] + d[0] * n_px)), int(round(px[1] + d[1] * n_px)))

    # --- the selector --------------------------------------------------------------------------
    def act(self, obs: dict, edges) -> Decision:
        """edges: (rows, cols, P(physical)) of the frame's edge pixels V_d (None for planners
        that use no edge classes)."""
        closed = np.asarray(obs["grippers_closed"]).astype(bool)
        n_path = int(self.cfg["path_points"])
        H, F = self.holder, self.free
        if self.present is None:
            self.present = obs["gripper_poses"][H][:3].astype(float).copy()
        if self.phase.startswith("regrasp"):
            return self._regrasp(obs, closed, n_path)
        z_ee = z_ee_from(obs["extrinsics"], obs["gripper_poses"][H])
        if self.phase in ("spread", "unfold", "tension", "verify") and not closed[F]:
            self.phase = "retreat"          # the free hand lost the cloth
        if self.phase == "follow_check":
            if closed[F] and self.cfg["follow"].get("then", "spread") == "look" and not self.looked:
                # seed 003: the slide reveals the corner, which is then grasped from a new frame
                self.looked = True
                self.phase = "retreat"
                return Decision(_action("release", F, n_path), "release", "follow",
                                note="the slide may have revealed the corner: release and look again")
            self.phase = "grasp_check"
        if self.phase == "grasp_check":
            self.phase = "spread" if closed[F] else "analyse"
            self.misses = 0 if closed[F] else self.misses + 1
            if not closed[F]:
                return self._retreat(obs, n_path, "analyse", "the grasp found no cloth: free hand out of view")
        if self.phase == "retreat":
            return self._retreat(obs, n_path, "analyse", "free hand out of view")
        if self.phase == "analyse" and closed[F]:
            self.phase = "retreat"
            return Decision(_action("release", F, n_path), "release", "analyse", note="free hand must be empty")

        if self.phase == "spread":
            h, f, across = self._across(obs)
            dist = max(float(np.linalg.norm(f - h)), float(self.cfg["spread"]["min_distance"]))
            target = h + across * dist
            target[2] = h[2]
            self.phase = "unfold"
            return Decision(_action("move", F, n_path, path=np.repeat(target[None], n_path, 0)), "move", "spread",
                            note="free hand level with the presenting hand")
        if self.phase == "unfold":
            self.phase = "tension"
            self.pulls, self.last_area = 0, None
            return Decision(_action("unfold", F, n_path), "unfold", "unfold")
        if self.phase == "tension":
            d = self._tension(obs, z_ee, n_path)
            if d is not None:
                return d
            self.phase = "verify"
        if self.phase == "verify":
            ok, why, checks = self.verify(obs, edges, z_ee)
            if ok:
                return Decision(None, "done", "verify", note=why, checks=checks)
            self.avoid_side = self.acted_side if self.avoid_side != self.acted_side else None
            self.rejects += 1
            self.phase = "restart"
            return Decision(_action("release", F, n_path), "release", "verify", note="not unfolded: " + why,
                            checks=checks)
        if self.phase == "restart":
            return self._retreat(obs, n_path, "restart_shake", "free hand out of view")
        if self.phase == "restart_shake":
            self.phase = "analyse"
            self.rotations = 0
            lim = self.cfg["verify"].get("max_rejects")
            if self.cfg["recover"] == "regrasp" and lim is not None and self.rejects >= int(lim):
                # the same hanging shape gives the same grasp and the same spread again
                mask = silhouette(obs["depth"], z_ee, self.gamma, int(self.cfg["corners"]["close_px"]))
                self.shakes = 0
                return self._regrasp_start(obs, {"mask": mask}, n_path,
                                           f"{self.rejects} spreads rejected: regrasp the lowest point")
            return self._shake(obs, n_path, "restart")

        if self._moving(obs):
            self.waits += 1
            return Decision(_action("wait", F, n_path), "wait", "analyse",
                            note=f"the cloth still moved when the frame was taken: wait ({self.waits} of "
                                 f"{self.cfg['wait']['max_waits']})")
        self.waits = 0
        return self._analyse(obs, edges, z_ee, n_path)

    def _moving(self, obs) -> bool:
        """The frame was taken before the cloth came to rest (obs settled = 0) and policy.wait
        allows another Wait: a grasp aimed on it would arrive where the corner was. An
        observation without the flag counts as still."""
        s = obs.get("settled")
        moving = s is not None and not bool(np.asarray(s).reshape(-1)[0])
        return moving and self.waits < int(self.cfg["wait"]["max_waits"])

    def _analyse(self, obs, edges, z_ee: float, n_path: int) -> Decision:
        """Seed 003's selector on one frame (the free hand empty and out of view)."""
        H, F = self.holder, self.free
        rows, cols, prob = edges
        gpx = self._gripper_pixels(obs)[H]
        a = analyse(obs["depth"], z_ee, self.gamma, rows, cols, prob, self.cfg["corners"], held_px=gpx)
        if self.state_model is not None:
            self._learned_states(a, obs["depth"], z_ee, edges)
        mask = a["mask"]
        gx = float(gpx[0])
        cand = [a[s] for s in ("left", "right")]
        # a side to act on beats one to rotate or shake for; among those, the side whose grasp
        # just failed to unfold comes second; then the pattern's priority, then the farther point
        act = lambda l: l.state in ACTIONABLE and getattr(l, "actionable", True)
        # (a forward fold the learned pattern names but with nothing found to act on ranks as unknown)
        rank = lambda l: PRIORITY.index(l.state if act(l) or l.state not in ACTIONABLE else UNKNOWN)
        # (look_again) a confident reading to act on comes before an unsure one: before everything
        # but whether a side has anything to act on (rank "confidence"), or only between points
        # whose readings lead to the same action, a grasp or a Follow-Edge, after the side whose
        # grasp just failed to unfold has gone second (rank "action")
        if self.cfg["look_again"]["rank"] == "confidence":
            key = lambda l: (not act(l), self._unsure(l), l.side == self.avoid_side, rank(l))
        else:
            key = lambda l: (not act(l), l.side == self.avoid_side, rank(l) > PRIORITY.index(FORWARD_VISIBLE),
                             self._unsure(l), rank(l))
        cand.sort(key=lambda l: key(l) + (-abs(l.pixel[0] - gx),))
        best = cand[0]
        grab = self._override(best, cand, act)
        if grab is not None:
            return self._grasp_override(obs, a, grab, n_path)
        if not act(best) and best.state in ACTIONABLE:
            self.rotations = 0
            return self._shake(obs, n_path, "analyse", a, best, best.reason)
        if act(best) and self._unsure(best) and self.rotations < int(self.cfg["max_rotations"]):
            deg = self.cfg["look_again"].get("rotate_deg")
            return self._rotate(a, best, n_path, best.reason + f"; p {best.p:.2f} < look_again.min_p: "
                                "rotate and look again", deg)
        g = self.cfg["grasp"]
        if self.misses >= int(g["max_misses"]):
            self.misses = 0
            return self._shake(obs, n_path, "analyse", a, best, f"{g['max_misses']} grasps in a row found no cloth")
        inward = int(g["inward_px"]) * (1 + self.misses)   # each miss aims further into the cloth
        why = self._instead(best, cand[1], a)
        if why:
            if self.cfg["follow"]["outline_instead"] == "rotate":
                return self._rotate(a, cand[1], n_path, best.reason + "; " + why)
            self.outline_regrasps += 1
            self.shakes = 0
            return self._regrasp_start(obs, a, n_path, best.reason + "; " + why)
        if best.state in ACTIONABLE:
            self.acted_side = best.side
            self.shakes = 0
        if best.state != FORWARD_HIDDEN:
            self.looked = False
        if best.state in (REAL_CORNER, FORWARD_VISIBLE):
            pct = g.get("depth_percentile_visible") if best.state == FORWARD_VISIBLE else None
            return self._grasp(obs, a, best.side, best.corner, n_path, best.reason, pct)
        if best.state == FORWARD_HIDDEN:
            pts, world = self.follow_path(best.path, obs, mask, inward, n_path)
            self.phase = "follow_check"
            share = outline_share(best.path, a["geometry"]["contour_mask"]) if "geometry" in a else float("nan")
            return Decision(_action("follow_edge", F, n_path, path=world), "follow_edge", "analyse", a, best.side,
                            pts, best.reason + f"; {share:.2f} of the followed edge on the outline")
        if best.state == BACKWARD and self.rotations < int(self.cfg["max_rotations"]):
            return self._rotate(a, best, n_path, best.reason)
        self.rotations = 0
        return self._shake(obs, n_path, "analyse", a, best, best.reason or "no pattern")

    def _override(self, best, cand, act):
        """(locator.override_p) the lateral point to grasp at the corner locator's peak instead of
        best's Rotate, Follow-Edge or Shake: of those with a grab, the one whose grasp did not just
        fail to unfold, then the surer. None when best is a real or visible corner to grasp (the
        selector's own grasp goes first) or grasp.max_misses grasps in a row found no cloth (the
        selector's Shake comes first)."""
        if act(best) and best.state in (REAL_CORNER, FORWARD_VISIBLE):
            return None
        if self.misses >= int(self.cfg["grasp"]["max_misses"]):
            return None
        grabs = [l for l in cand if l.grab is not None]
        return max(grabs, key=lambda l: (l.side != self.avoid_side, l.grab_p)) if grabs else None

    def _grasp(self, obs, a: dict, side: str, corner, n_path: int, note: str, percentile=None) -> Decision:
        """Grasp image point corner with the free hand: moved into the cloth by inward_px per
        grasp that found no cloth in a row (each miss aims further in), then the grasp check."""
        px = self.inward(corner, a["mask"], int(self.cfg["grasp"]["inward_px"]) * (1 + self.misses))
        self.phase = "grasp_check"
        target = self.to_world(px, obs, a["mask"], percentile)
        return Decision(_action("grasp", self.free, n_path, target=target), "grasp", "analyse", a, side, [px], note)

    def _grasp_override(self, obs, a: dict, lat, n_path: int) -> Decision:
        """Grasp the free corner the locator is sure of at lateral point lat, as a real corner's grasp."""
        self.acted_side, self.shakes, self.looked = lat.side, 0, False
        return self._grasp(obs, a, lat.side, lat.grab, n_path,
                           lat.reason + f"; the corner locator sees a free corner (p {lat.grab_p:.2f} >= "
                                        f"locator.override_p): grasp its peak instead")

    def _unsure(self, lat) -> bool:
        """(policy.look_again.min_p) lat's learned reading is one to act on, but less probable than
        min_p: a wrong grasp costs a release, a retreat and a new look, a Rotate one action and a
        new view of the same two lateral points."""
        lim = self.cfg["look_again"]["min_p"]
        return lim is not None and lat.p is not None and lat.state in ACTIONABLE and lat.p < float(lim)

    def _rotate(self, a: dict, lat, n_path: int, note: str, deg=None) -> Decision:
        """Rotate the presenting hand by deg (None: rotate_deg), for lateral point lat (counted:
        max_rotations)."""
        self.rotations += 1
        deg = self.cfg["rotate_deg"] if deg is None else deg
        return Decision(_action("rotate", self.holder, n_path, angle=np.radians(float(deg))),
                        "rotate", "analyse", a, lat.side, [lat.pixel], note)

    def _instead(self, best, other, a: dict) -> str:
        """(follow.outline_share) why the Follow-Edge that `best` would make gives way to
        follow.outline_instead, or "": at least outline_share of the followed path runs on the
        silhouette's outline and the other lateral point reads folded backward; a Rotate while
        Rotates remain (max_rotations), a regrasp of the lowest point once per attempt. On the
        training towel the hem a hidden reading follows there leads down the outline to the
        diagonal corner, away from the corner hidden behind the front layer."""
        f = self.cfg["follow"]
        lim = f.get("outline_share")
        if lim is None or best.state != FORWARD_HIDDEN or not best.path or other.state != BACKWARD \
                or "geometry" not in a:
            return ""
        then = f["outline_instead"]
        if then == "rotate" and self.rotations >= int(self.cfg["max_rotations"]):
            return ""
        if then == "regrasp" and self.outline_regrasps >= 1:
            return ""
        share = outline_share(best.path, a["geometry"]["contour_mask"])
        if share < float(lim):
            return ""
        return (f"{share:.2f} of the followed edge on the outline >= follow.outline_share, the "
                f"{other.side} point folded backward: {then} instead")

    def follow_path(self, path, obs, mask, inward: int, n_path: int) -> tuple[list, np.ndarray]:
        """(image points, world waypoints) of a Follow-Edge along the followed hem `path` (col,
        row), extended follow.extension_px past its visible end in the direction of its last
        follow.direction_points points."""
        path = np.asarray(path, float)
        f = self.cfg["follow"]
        ext = float(f["extension_px"])
        if len(path) >= 2 and ext > 0:
            d = path[-1] - path[max(0, len(path) - int(f["direction_points"]))]
            path = np.vstack([path, path[-1] + d / (np.linalg.norm(d) + 1e-9) * ext])
        pts = [self.inward(p, mask, inward) for p in resample(path, n_path)]
        return pts, np.stack([self.to_world(p, obs, mask) for p in pts])

    def _learned_states(self, a: dict, depth, z_ee: float, edges) -> None:
        """Replace each lateral point's pattern with the learned classifier's, and find where to
        act for it (the corner locator's peak, or corners.locate); a pattern with nothing to act
        on is judged but not acted on."""
        probs = self.state_model.probabilities(depth, z_ee, *edges, a)
        lc = self.cfg.get("locator") or {}
        use = {STATE_NAMES.index(n) for n in lc.get("states") or ()}
        over = lc.get("override_p")
        found = self.locator.locations(depth, z_ee, *edges, a) \
            if self.locator is not None and (use or over is not None) else {}
        min_hidden = self.cfg["follow"].get("min_p")
        for side, p in probs.items():
            lat = a[side]
            state, doubt = read_state(p, min_hidden)
            corner, path, where = self.target(a, lat, state, found.get(side) if state in use else None)
            lat.geometric, lat.probs = lat.state, [round(float(x), 4) for x in p]
            lat.state, lat.corner, lat.path, lat.p = state, corner, path, float(p[state])
            lat.actionable = not (state in (REAL_CORNER, FORWARD_VISIBLE) and corner is None) and \
                not (state == FORWARD_HIDDEN and not path)
            lat.reason = (f"learned: {lat.state_name} (p {lat.p:.2f}; geometric: {STATE_NAMES[lat.geometric]})"
                          + (f"; {where}" if where else "") + doubt)
            lat.present = round(float(found[side][1]), 4) if side in found else None
            lat.grab = lat.grab_p = None
            if over is not None and state in self.override_states and side in found \
                    and found[side][1] >= float(over) and "geometry" in a:
                # any free corner adjacent to the held one will do, the point's own or the other
                lat.grab = self.locator_target(a, found[side])[0]
                lat.grab_p = found[side][1] if lat.grab is not None else None

    def target(self, a: dict, lat, state: int, found=None) -> tuple:
        """(corner, path, note) to act on for lateral point lat judged `state`: found, the corner
        locator's (peak pixel, P(present)) for it, when present enough and not an excluded corner;
        else corners.locate's hem-following."""
        corner, path, where = locate(a, lat, state, self.cfg["corners"])
        if found is None or "geometry" not in a:     # (no geometry: no cloth in view)
            return corner, path, where
        px, note = self.locator_target(a, found)
        return (corner, path, where + f" ({note})") if px is None else (px, None, note)

    def locator_target(self, a: dict, found) -> tuple:
        """(pixel or None, note): the corner locator's (peak pixel, P(present)) as a grasp target,
        moved onto the cloth; None when P(present) < locator.min_presence or the peak is the lowest
        point or the held corner (corners.analyse's geometry must be in a)."""
        px, present = found
        if present < float(self.cfg["locator"]["min_presence"]):
            return None, f"the corner locator sees no free corner: p {present:.2f}"
        px = self.on_cloth(px, a["mask"])
        bad = a["geometry"]["excluded"](px)
        if bad:
            return None, f"the corner locator's peak is at {bad}"
        return px, f"the corner locator's peak (p {present:.2f})"

    @staticmethod
    def on_cloth(px, mask) -> tuple:
        """px, or the silhouette pixel nearest to it when it lies off the cloth."""
        c, r = int(px[0]), int(px[1])
        H, W = mask.shape
        if 0 <= r < H and 0 <= c < W and mask[r, c]:
            return c, r
        rr, cc = np.nonzero(mask)
        k = int(np.argmin((rr - r) ** 2 + (cc - c) ** 2))
        return int(cc[k]), int(rr[k])

    def _shake(self, obs, n_path: int, phase: str, analysis=None, lat=None, note: str = "") -> Decision:
        """Shake, or (recover: regrasp) hang the towel from the other corner when the last Shake
        did not lead to a grasp: shaking again would show the same frames."""
        side, px = (lat.side, [lat.pixel]) if lat is not None else (None, [])
        self.looked = False        # a Shake (or a regrasp) ends a run of hidden readings
        if self.cfg["recover"] == "regrasp" and self.shakes >= int(self.cfg["max_shakes"]) and analysis is not None:
            self.shakes = 0
            return self._regrasp_start(obs, analysis, n_path, note + "; shaken already: regrasp the lowest point")
        self.shakes += 1
        return Decision(_action("shake", self.holder, n_path), "shake", phase, analysis, side, px, note)

    def _regrasp_start(self, obs, analysis, n_path: int, note: str) -> Decision:
        mask = analysis["mask"]
        self.looked = False
        if mask.sum() < self.cfg["corners"]["min_cloth_px"]:
            return Decision(_action("shake", self.holder, n_path), "shake", "analyse", analysis, note="no cloth to regrasp")
        lift = self._lift(obs, mask, n_path, note)
        if lift is not None:
            return lift
        px = self.inward(lowest_point(mask), mask, int(self.cfg["grasp"]["inward_px"]))
        self.phase = "regrasp_check"
        self.rotations = 0
        return Decision(_action("grasp", self.free, n_path, target=self.to_world(px, obs, mask)), "grasp",
                        "regrasp", analysis if "left" in analysis else None, None, [px], note)

    def _lift(self, obs, mask, n_path: int, note: str):
        """A Move that lifts the presenting hand by regrasp.lift_m when the silhouette reaches the
        frame's bottom (the lowest point may hang out of view), or None."""
        r = self.cfg["regrasp"]
        lift, most = float(r.get("lift_m") or 0.0), int(r.get("max_lifts") or 0)
        rows = np.flatnonzero(np.asarray(mask).any(1))
        if lift <= 0 or self.lifts >= most or not len(rows) or rows[-1] < mask.shape[0] - 1 - int(r["bottom_px"]):
            return None
        target = obs["gripper_poses"][self.holder][:3].astype(float) + np.array([0.0, 0.0, lift])
        uv, _ = project(target[None], obs["intrinsics"].astype(float), obs["extrinsics"].astype(float))
        if uv[0][1] < float(r["top_px"]):
            return None                     # the hand (and the held corner) would leave the frame's top
        self.lifts += 1
        self.phase = "regrasp_lift"
        return Decision(_action("move", self.holder, n_path, path=np.repeat(target[None], n_path, 0)), "move",
                        "regrasp", note=(note + "; " if note else "")
                        + f"the silhouette reaches the frame's bottom: lift {lift:g} m and look again")

    def _regrasp(self, obs, closed, n_path: int) -> Decision:
        """The phases of a regrasp (see the module docstring), one Env action each."""
        H, F = self.holder, self.free
        if self.phase == "regrasp_lift":
            z_ee = z_ee_from(obs["extrinsics"], obs["gripper_poses"][H])
            mask = silhouette(obs["depth"], z_ee, self.gamma, int(self.cfg["corners"]["close_px"]))
            return self._regrasp_start(obs, {"mask": mask}, n_path, f"after {self.lifts} lift(s)")
        if self.phase == "regrasp_check":
            self.lifts = 0                    # the grasp was made: the next regrasp may lift again
            if not closed[F]:
                self.misses += 1
                return self._retreat(obs, n_path, "analyse", "the regrasp found no cloth: free hand out of view")
            h, _, across = self._across(obs)
            target = h + across * float(self.cfg["regrasp"]["side"])
            self.phase = "regrasp_release"
            return Decision(_action("move", F, n_path, path=np.repeat(target[None], n_path, 0)), "move", "regrasp",
                            note="lowest point lifted level with the presenting hand")
        if self.phase == "regrasp_release":
            self.phase = "regrasp_retreat"
            self.holder, self.free = F, H     # the hands swap roles
            return Decision(_action("release", H, n_path), "release", "regrasp", note="the presenting hand lets go")
        if self.phase == "regrasp_retreat":
            # here H holds the towel (the new holder) and F is the open, old presenting hand
            r = self.cfg["retreat"]
            f = obs["gripper_poses"][F][:3].astype(float)
            _, _, across = self._across(obs)
            target = f + across * float(r["side"]) + np.array([0.0, 0.0, float(r["up"])])
            self.phase = "regrasp_center"
            return Decision(_action("move", F, n_path, path=np.repeat(target[None], n_path, 0)), "move", "regrasp",
                            note="the old presenting hand leaves the view")
        self.phase = "analyse"
        self.misses = self.rotations = self.shakes = self.rejects = self.lifts = 0
        self.avoid_side = None
        return Decision(_action("move", H, n_path, path=np.repeat(self.present[None], n_path, 0)), "move", "regrasp",
                        note="the new holder takes the presenting position")

    def _retreat(self, obs, n_path: int, then: str, note: str) -> Decision:
        """Move the open free hand up and sideways, out of the camera's view, so that its body
        does not join the cloth's silhouette in the next frame."""
        r = self.cfg["retreat"]
        h, _, across = self._across(obs)
        target = h + across * float(r["side"]) + np.array([0.0, 0.0, float(r["up"])])
        self.phase = then
        return Decision(_action("move", self.free, n_path, path=np.repeat(target[None], n_path, 0)), "move", "retreat",
                        note=note)

    def _across(self, obs):
        """Presenting and free hand positions, and the horizontal unit vector across the camera's
        view that points from the presenting hand toward the free hand's side."""
        h = obs["gripper_poses"][self.holder][:3].astype(float)
        f = obs["gripper_poses"][self.free][:3].astype(float)
        ex = obs["extrinsics"][:3, 0].astype(float).copy()
        ex[2] = 0
        ex /= np.linalg.norm(ex)
        return h, f, ex if (f - h) @ ex >= 0 else -ex

    @staticmethod
    def _gripper_pixels(obs) -> np.ndarray:
        """(2, 2) image (col, row) of both grippers."""
        return project(obs["gripper_poses"][:, :3].astype(float), obs["intrinsics"].astype(float),
                       obs["extrinsics"].astype(float))[0]

    def below_hands(self, obs, z_ee):
        """The cloth's silhouette below the line through the two held points' pixels (the
        grippers' bodies stand above them), and the grippers' pixel columns and rows; the mask is
        None where too little cloth is in view."""
        mask = silhouette(obs["depth"], z_ee, self.gamma, int(self.cfg["corners"]["close_px"]))
        gu, gv = self._gripper_pixels(obs).T
        if mask.sum() < self.cfg["corners"]["min_cloth_px"]:
            return None, gu, gv
        line = hands_line(gu, gv, mask.shape[1])
        mask = mask & (np.arange(mask.shape[0])[:, None] >= line[None, :] + float(self.cfg["verify"]["gripper_margin_px"]))
        return (mask if mask.sum() >= self.cfg["corners"]["min_cloth_px"] else None), gu, gv

    def _tension(self, obs, z_ee: float, n_path: int) -> Decision | None:
        """One more outward pull of the free hand, or None when the towel is taut: the last pull
        grew the silhouette's metric area below the hands by less than tension.min_gain, or
        tension.max_pulls were made (0 = off)."""
        t = self.cfg["tension"]
        if self.pulls >= int(t["max_pulls"]):
            return None
        mask, _, _ = self.below_hands(obs, z_ee)
        if mask is None:
            return None
        area = metric_area(obs["depth"], obs["intrinsics"], mask)
        if not keep_pulling(area, self.last_area, self.pulls, t):
            return None
        note = ("pull taut" if self.last_area is None else
                f"pull taut: the last pull grew the area {100 * (area / self.last_area - 1):.1f} %")
        self.pulls, self.last_area = self.pulls + 1, area
        _, f, across = self._across(obs)
        target = f + across * float(t["step"])
        return Decision(_action("move", self.free, n_path, path=np.repeat(target[None], n_path, 0)), "move", "tension",
                        note=note)

    def verify(self, obs, edges, z_ee) -> tuple[bool, str, dict]:
        """From the frame: is the cloth spread between the two hands? Its silhouette must fill its
        minimum-area rectangle and be its own mirror image about the hands' bisector (shape_ok),
        no flap may hang outward past a hand, and (min_physical > 0) its outline must
        be mostly hem (physical edge pixels; skipped when edges is None).
        Returns (done, why, the measured values)."""
        v = self.cfg["verify"]
        mask, gu, gv = self.below_hands(obs, z_ee)
        if mask is None:
            return False, "no cloth below the grippers", {}
        contour = outline(mask)
        fill = rect_fill(mask, contour)
        raw = symmetry(mask, gu, gv)
        span = float(np.linalg.norm(obs["gripper_poses"][0, :3].astype(float) - obs["gripper_poses"][1, :3].astype(float)))
        sym = span_symmetry(raw, span, v.get("span_ref_m"))
        if edges is None:     # a planner without edge classes (hough.py): the shape alone
            phys = 1.0
        else:
            rows, cols, prob = edges
            on = outline_band(contour, mask.shape, self.cfg["corners"]["contour_px"])[rows, cols]
            phys = float((prob[on] > self.cfg["corners"]["threshold"]).mean()) if on.any() else 0.0
        over = overhang_px(mask, gu, gv, int(v["corner_rows_px"]))
        lim, min_sym, taper = v.get("max_overhang_px"), v["min_symmetry"], v.get("taper")
        ok = spread_ok(fill, sym, phys, max(over), v)
        checks = {"fill": round(fill, 4), "physical": round(phys, 4), "overhang_px": [round(o, 1) for o in over],
                  "symmetry": round(raw, 4), "span_m": round(span, 4)}
        if v.get("span_ref_m") is not None:
            checks["span_symmetry"] = round(sym, 4)
        alt = "" if not taper else f" or fill >= {taper['min_fill']} with symmetry >= {taper['min_symmetry']}"
        sname = "symmetry" if v.get("span_ref_m") is None else f"symmetry at a {v['span_ref_m']} m span"
        return ok, (f"fill {fill:.2f} (>= {v['min_fill']}), {sname} {sym:.2f} (>= {min_sym}){alt}, outline "
                    f"physical {phys:.2f} (>= {v['min_physical']}), overhang {over[0]:.0f}/{over[1]:.0f} px "
                    f"(<= {lim})"), checks
