# Seed 003's folding-pattern action selector (src/unfolding/policy.py). Image sizes are in pixels
# of the 512x424 depth frame; the paper gives none of these values, they are chosen here.
method: own              # perception in the loop: own | fused | local | global (oracle: separate mode)
path_points: ${world.env.path_points}
pattern: learned         # learned: the corner-state classifier (statenet.py; models.corner_state)
                         # geometric: seed 003's reading of the edges at each lateral point (corners.py)
state_tta: null          # (pattern: learned) average the classifier over augmented copies of each window,
                         # as it was trained (statetrain's augment), e.g. {relief: [0.8, 1.0, 1.25], shift_px: 2}:
                         # relief factors x (no shift and +-shift_px along each axis); null = off
rotate_deg: 180.0        # Rotate: a backward fold turns into a forward one seen from the other face
max_rotations: 2         # consecutive Rotates before a Shake instead
recover: regrasp         # regrasp | shake: what follows a Shake that led to no grasp (seed 003
                         # shakes again; see policy.py's docstring for why regrasp)
max_shakes: 1            # Shakes without a grasp in between (a restart's Shake counts) before recover
regrasp:
  side: 0.12             # m: the lifted lowest point is held this far beside the presenting hand
  lift_m: 0.08           # m: when the silhouette reaches the frame's bottom (within bottom_px rows),
                         # the lowest point may hang out of view: the presenting hand lifts the towel
                         # this much and the frame is looked at again before the grasp (0 = never)
  max_lifts: 2           # lifts per regrasp
  bottom_px: 1           # rows from the frame's bottom that count as reaching it
  top_px: 12             # no lift that would put the presenting hand above this image row
corners:                 # corner analysis (src/unfolding/corners.py)
  close_px: 2            # morphological closing of the depth-band silhouette (sensor dropouts)
  min_cloth_px: 200      # fewer silhouette pixels than this: no cloth in view
  contour_px: 3          # width of the outline band when telling outline edges from inner ones
  tie_px: 1.0            # contour points within this of the extreme column tie for lateral point
  ring_px: 16            # edges leaving a lateral point: runs of edge pixels on this circle
  ring_width_px: 3       # a branch's pixels lie within this of the circle
  branch_pad_px: 1.5     # a branch's angular span is widened by this arc on each side when its pixels are gathered
  inner_px: 7            # the followed inner edge starts outside this radius
  reach_px: 3            # ... and within inner_px + reach_px of the point
  min_px: 3              # branches with fewer pixels are noise
  straight_deg: 135.0    # two physical edges meeting at more than this are one straight hem
  link_px: 1             # gaps in Canny's lines bridged when grouping / following edge pixels
  threshold: ${threshold}  # P(physical) above which an edge (branch) counts as physical
  min_len_px: 10         # a followed inner edge shorter than this is not an edge
  simplify_px: 3.0       # Douglas-Peucker tolerance of the followed edge
  corner_angle_deg: 40.0 # a turn this sharp along the followed hem is the visible corner
  min_segment_px: 6      # segments shorter than this do not make a corner
  diagonal_px: 10        # no grasp within this of the silhouette's lowest point (the corner diagonal
                         # to the held one: within 2.1 px in 99 % of frames, never an adjacent
                         # corner within 12 px) or of the presenting gripper (the held corner)
  junction_px: 3         # a followed hem ending this close to a non-physical edge runs under it
locator:                 # (pattern: learned) the corner to grasp from the corner locator, a heat map on
                         # the corner-state window (statenet.CornerLocatorModel, models.corner_locator)
  states: [real_corner, forward_visible]   # patterns whose corner it names ([] = follow the hem,
                         # corners.locate). On the training towel's validation configurations (make
                         # grasp-aim) the target lies within corner_tol of a free corner for 98.3 % of
                         # real corners (the lateral point: 92.2 %) and 98.4 % of visible ones (the
                         # hem's first turn: 42.9 %)
  min_presence: 0.5      # its P(a free corner in the window) below which the hem is followed instead
  override_p: 0.95       # a lateral point read as one of override_states whose locator P(a free corner in
                         # the window) is at least this is grasped at the locator's peak instead of its
                         # pattern's Follow-Edge or Shake, when no real or visible corner is read to grasp
                         # (null = off; the geometric pattern ignores it). Success needs adjacent corners,
                         # not the lateral point's own: any free corner adjacent to the held one in view will
                         # do (scripts/locator_override.py). 0.95 was chosen on the training towel's held-out
                         # points (docs/locator_override_heldout24.txt). The default since the twenty-seventh
                         # session: on b's fresh 100350-100549 it unfolded 194/200 against 184 (27 changed
                         # attempts better, 4 worse; docs/locator_override_hidden_b_s100350_549.txt)
  override_states: [forward_hidden, unknown]   # the readings override_p may overrule (of folded_backward,
                         # forward_hidden, unknown). On b's 100150-100249 its grasps on points read backward
                         # held a corner 0 of 6 (docs/locator_override_b_s100150_249.txt), so they are not
                         # overruled: the free corner the locator sees there lies behind the sheet
wait:                    # (this project's addition) a frame taken while the cloth still moved (the
                         # Env's settled flag: world.settle's max_time ran out) is not analysed: the
                         # robot waits (an Env Wait, one more settle) and looks again, up to max_waits
                         # times in a row, then acts on the frame it has. The large, heavy cloth c
                         # still turns at 5-7 cm/s 4 s after a Rotate (it may not settle after the
                         # initial position either), and its grasps then found no cloth where the
                         # corner had been (0 = never wait)
  max_waits: 2
grasp:
  depth_window_px: 3     # depth of the target: a low percentile of the cloth pixels within this
  depth_percentile: 25   # radius (the silhouette's flying pixels lie behind the cloth)
  depth_percentile_visible: 0  # the same for a corner read as folded forward, visible (null =
                         # depth_percentile). Its corner lies on the flap in front of the sheet, and a
                         # thin flap can fill less than a quarter of the window: 0 takes the nearest
                         # layer. The default since the forty-third session: on fresh seeds 100900+
                         # of a-d (290 attempts, pre-registered) it unfolded 284 against 279 with
                         # null, 24 changed attempts better and 11 worse (sign test p 0.020), 7.61
                         # actions against 7.96 (docs/grasp_visible_depth_loop2_prereg.txt,
                         # docs/grasp_visible_depth_loop2.txt). The first closed-loop check (b
                         # 100740-100799) had unfolded 55/60 against 57/60: on a hidden fold misread
                         # as visible the nearest layer is the flap over the corner.
  push_in: 0.004         # m along the viewing ray: the sensor sees the cloth's front face
  inward_px: 2           # image targets are moved this far toward the cloth's centroid
  max_misses: 3          # grasps in a row that find no cloth (each aims further in) before a Shake
follow:
  extension_px: 12       # Follow-Edge continues this far past the end of the visible hem
  direction_points: 6    # ... in the direction of the hem's last this many path points
  then: spread           # after the slide: spread (go on to the Unfold with what the slide holds) or look
                         # (seed 003's "reveal the corner, grasp it": release, look again and act on the
                         # new frame; one look per run of hidden readings, a second slide in a row
                         # spreads). Not look: on the training towel's true hidden corners
                         # (scripts/follow_edge_probe.py --finish, 17 of 101 scanned resets) both unfold
                         # 17/17 and look takes fewer actions (9.8 against 13.6), but slides made on
                         # visible folds read as hidden can end on the corner, and look lets go of it;
                         # on b look unfolded 85/100 against 94 (docs/follow_edge_probe_train.txt)
  min_p: 0.55            # (pattern: learned) a forward-hidden reading with P(forward_hidden) below this
                         # whose runner-up is folded backward is read as backward (Rotate; null = off).
                         # On the training towel's validation configurations (own edges) the net reads
                         # 7 backward and visible points as hidden at P 0.49-0.51 with P(backward)
                         # 0.46-0.50; the hidden ones it reads right have P >= 0.58 but one (0.51).
                         # 0.55 raises its per-lateral-point accuracy there from 88.8 to 89.5 % (640)
  outline_share: 0.5     # a hidden reading whose followed edge has at least this share of its points on the
                         # silhouette's outline, with the other lateral point folded backward, makes
                         # outline_instead instead of the Follow-Edge (null = never, seed 003's order; 0 =
                         # whatever the path). On the training towel the path there runs down the outline
                         # hem to the diagonal corner, away from the corner hidden behind the front layer:
                         # 10 such slides in 32 attempts, each one rejected after the Unfold. Instead, a
                         # regrasp unfolded the 10 in 134 actions (the slide: 160), a Rotate 9/10 in 147
                         # (docs/follow_edge_instead_train.txt). Every path there lay on the outline, so
                         # the share was not tuned: 0.5 = mostly along the outline
  outline_instead: regrasp  # regrasp (the lowest point, once per attempt) | rotate (while max_rotations allows)
look_again:              # (pattern: learned; this project's addition) a reading to act on whose P(state)
                         # is below min_p is not acted on while Rotates remain (max_rotations, shared
                         # with the backward folds' Rotates): the presenting hand turns by rotate_deg
                         # and the new frame is read; a confident reading to act on at the other
                         # lateral point goes first. null = act on every reading. On the training
                         # towel's held-out points (data/heldout_train_s2, scripts/state_confidence.py)
                         # the release's classifier is right on 49.5 % of the points it reads at
                         # P 0.6-0.7, 66.6 % at 0.7-0.8, 76.5 % at 0.8-0.9, 98.0 % at >= 0.9. Tried at
                         # 0.8 on seeds 100060-100089 of a-d: 112/120 unfolded as without, per step
                         # +2.6 [-0.1, +5.5] points, b 2 fewer; not adopted (docs/look_again_p30.txt)
  min_p: null
  rank: confidence       # where an unsure reading ranks against the other lateral point's: confidence =
                         # after every confident reading to act on (tried at 0.8 above); action = only
                         # after a confident one that leads to the same action (a grasp of a real or
                         # visible corner, or a Follow-Edge), so a hidden reading never goes before a
                         # corner to grasp for being confident (b's 2 attempts lost at 0.8 did).
                         # Tried, 0.8 with action, on seeds 100090-100119 of a-d: 118/120 unfolded
                         # as without, per step -2.3 [-4.9, +0.4]; not adopted (docs/look_again_rank_p30.txt)
  rotate_deg: null       # the look-again Rotate's turn; null = rotate_deg (180: the same two lateral points
                         # seen from the other face). A quarter turn (90) shows other parts of the cloth,
                         # whose misreadings are nearly independent of this view's (docs/view_agreement.txt)
                         # Tried, 90 with min_p 0.8, on seeds 100550-100579 of a-d: 115/120 unfolded as
                         # without, per step -3.3 [-6.5, -0.1]; not adopted (docs/look_quarter.txt)
spread:
  min_distance: 0.1      # m: the free hand is moved at least this far from the presenting hand
tension:                 # after Unfold (this project's addition): pull the free hand outward while
                         # the silhouette below the hands still grows (the towel pulled taut)
  step: 0.02             # m: each pull
  min_gain: 0.01         # stop once a pull grew the silhouette's metric area by less than this
  max_pulls: 2           # pulls per Unfold at most (0 = off: verify right after Unfold). Chosen on
                         # scripted exact spreads of training-towel seeds 300000-300007
                         # (scripts/tension_pull.py): of the 6 with adjacent corners, coverage after
                         # Unfold 0.83-1.01 (4 below 0.98), where this rule stops 0.83-1.01 (those 4:
                         # 0.999-1.007); more pulls add < 0.01. At most two actions per spread
retreat:                 # after a release or a missed grasp the open free hand leaves the view
  side: 0.5              # m sideways (across the camera's view) from the presenting hand
  up: 0.4                # m above it
verify:                  # after Unfold, from the frame: done, or release and start again
  min_fill: 0.92         # silhouette area / its minimum-area rectangle. Chosen on training-towel
                         # attempts only (seeds 300000-300049, scripts/verify_thresholds.py): 0.85
                         # accepted 21 of 68 spreads that were not unfolded (a hand short of its
                         # corner, coverage < 0.9); 0.92 with max_overhang_px 10 accepts none and
                         # rejects 27 of 120 unfolded ones (each costs a restart)
  min_physical: 0.0      # fraction of outline edge pixels classified physical (seed 003's "the
                         # physical edges form a square"). Off: the edge models never see a spread
                         # towel, and their share does not tell unfolded (0.37-0.74) from not
                         # (0.39-0.77) on those steps; 0.7 rejected 76 of 120 unfolded spreads
  gripper_margin_px: 3   # the silhouette above the line through the held points (grippers) is cut
  corner_rows_px: 25     # a held corner: within this many rows below a hand, the cloth reaches
  max_overhang_px: 10    # at most this far outward past the hand's column (null = not checked).
                         # 14 before; 10 accepts none of the 68 not-unfolded spreads of training-
                         # towel seeds 300000-300049 (with min_fill 0.92), 14 accepts 3
  min_symmetry: 0.82     # mirror symmetry of the silhouette about the perpendicular bisector of the hands,
                         # at the span span_ref_m (null = not checked). A towel held by two adjacent
                         # corners is its own mirror image whatever its sag or taper. Chosen on scripted
                         # training-towel spreads only (scripts/verify_spreads.py, seeds 300000-300015,
                         # the free hand on the corner or 1, 2 vertices = 2.1, 4.2 cm off it along either
                         # hem; scripts/verify_features.py --pool --span-ref 0.42, docs/verify_spreads_span.txt):
                         # the highest that rejects no spread with a hand on or 1 vertex off its corner
                         # (0.824-0.982) and no flap past a hand. The raw-IoU rule before: 0.78
  span_ref_m: 0.42       # m: judge the symmetry as if the hands were this far apart (policy.span_symmetry:
                         # 1 - IoU grows like 2 d / span for a hand d short of its corner, and
                         # success.corner_tol is in metres); 0.42 = the training towel's mean side
                         # ((0.50 + 0.34) / 2). null = raw IoU. On the 80 scripted spreads the raw rule
                         # (0.78, taper 0.90) makes 3 false accepts / 3 false rejects, this one 1 / 3
  taper:                 # a second shape rule for soft cloths, which taper below the hands and so fill
    min_fill: 0.85       # their rectangle less (null = none). min_symmetry 0.87: above every scripted
    min_symmetry: 0.87   # training-towel spread with a hand 4.2 cm off its corner that passes fill 0.85
                         # and the overhang rule (<= 0.867 at span_ref_m). The raw-IoU rule before: 0.90
  max_rejects: 2         # (recover: regrasp) after this many rejected spreads since the last
                         # regrasp, the restart regrasps the lowest point instead of shaking: the
                         # same hanging shape gives the same grasp and the same spread (null = never)
hough:                   # method=hough (src/unfolding/hough.py): seed 000's search for the corner
  rotate_deg: 10.0       # turn when the corner is not seen (seed 000: a = 10 deg)
  max_turn_deg: 360.0    # after a full turn without a grasp: restart by regrasping the lowest point
  visible_threshold: 0.5 # the Hough forest's P(visible) at or above which the corner is grasped
