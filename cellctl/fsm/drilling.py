"""The drilling job's step classes (paper sec. 6 and DESIGN.md §3), one per kind, each with its lifecycle
(:class:`cellctl.fsm.steps.StepBehaviour`): SCAN, PLAN, then per reference hole APPROACH (PBVS), ALIGN
(IBVS), INSERT, CLAMP, DRILL (per nutplate hole), RELEASE, EXTRACT, ROTATE (between the nutplate holes),
RETRACT, and finally HOME.

What must hold is enforced by the steps *and* below them: the arm driver refuses motion while the tool
interlock (:mod:`cellctl.drivers.interlock`) sees the mandrel extended or clamped, the drill driver
refuses the spindle unless clamped, and every exit from DRILL stops the feed, backs it out and stops the
spindle before anything else.  The journal's hole table is written before each act (``drilling`` before
the spindle starts), so a crash mid-drill leaves the hole ``needs_inspection`` and it is never drilled
twice.

Where the perception or servoing stage is not usable in this cell (no camera device, the ``cellctl.vision``
/ ``cellctl.control.alignment`` modules missing), the job says so in the journal: SCAN with
``scan.method: nominal`` plans from the configured nominal plate model (labelled "nominal plate model (no
perception)"), APPROACH falls back to an IK move to the stance, and ALIGN records ``aligned: false`` with
the reason.  The daemon never reads the fakes' ground truth.
"""

from __future__ import annotations

import asyncio
import math
import time
from typing import Any

import numpy as np

from cellctl.fsm.drill_job import PLACED, PlannedHole, hole_steps, holes_from_model, holes_registered, nominal_holes
from cellctl.fsm.steps import HomeStep, StepBehaviour, StepKinds
from cellctl.foundation.geometry import invert

__all__ = ["DRILL_STEPS", "unwind_tool", "resume_tool_cycle", "ScanStep", "PlanStep", "ApproachStep", "AlignStep", "InsertStep",
           "ClampStep", "DrillStep", "ReleaseStep", "ExtractStep", "RotateStep", "RetractStep", "ReturnHomeStep"]


def _T(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def _Rz(theta: float) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(theta), math.sin(theta)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


class DrillStepBase(StepBehaviour):
    """What the drilling steps share: the job's spec, hand-eye, process parameters, the hole table."""

    @property
    def job(self) -> Any:
        return self.ctx.job.spec

    @property
    def running(self) -> Any:
        return self.ctx.job

    @property
    def journal(self) -> Any:
        return self.ctx.extras["journal"]

    @property
    def process(self) -> Any:
        return self.ctx.extras["process"]

    def he(self, name: str) -> np.ndarray:
        return getattr(self.ctx.extras["hand_eye"], name).matrix

    def param(self, name: str) -> float:
        """A process value: the job's override, else the cell's ``process`` section."""
        v = getattr(self.job.process, name, None)
        if v is not None:
            return float(v)
        p = self.process
        for section in (p.clamp, p.drill):
            if hasattr(section, name):
                return float(getattr(section, name))
        raise KeyError(name)

    @property
    def hole(self) -> PlannedHole:
        return self.running.holes_by_ref[self.step.hole]

    def hole_frame(self) -> np.ndarray:
        """B_T_h: refined by ALIGN when it measured the hole, else the plan's estimate."""
        refined = self.running.notes_private.get(("aligned_B_T_h", self.step.hole))
        return refined if refined is not None else self.hole.B_T_h

    def rotation_for(self, side: int) -> float:
        """The rotation about the mandrel axis that puts the drill over the nutplate hole ``side``."""
        E_T_S, E_T_D = self.he("E_T_S"), self.he("E_T_D")
        d = (invert(E_T_S) @ E_T_D)[:3, 3]
        return 0.0 if (d[0] >= 0) == (side > 0) else float(self.job.nutplate.rotate_rad)

    def mandrel_pose(self, side: int, above_m: float, B_T_h: np.ndarray | None = None) -> np.ndarray:
        """B_T_E with the split-pin tip S on the hole axis, ``above_m`` before the surface, x towards ``side``."""
        h = self.hole_frame() if B_T_h is None else B_T_h
        B_T_S = h @ _T(z=-above_m) @ _Rz(self.rotation_for(side))
        return B_T_S @ invert(self.he("E_T_S"))

    def first_side(self) -> int:
        return int(self.job.nutplate.sides[0])

    def set_hole(self, side: int, state: str, reason: str | None = None, **measured: Any) -> None:
        self.journal.set_hole(self.job.workpiece, self.hole.ref, side, state, reason=reason,
                              job_id=self.running.job_id, measured=measured or None)

    def hole_row(self, side: int) -> dict[str, Any] | None:
        return self.journal.hole(self.job.workpiece, self.hole.ref, side)

    async def move_linear(self, B_T_E: np.ndarray, speed: float = 0.05) -> None:
        await self.ctx.arm.move_linear(B_T_E, speed=speed, acceleration=0.5)

    def _tool_offsets(self) -> dict[str, np.ndarray]:
        return {"S": self.he("E_T_S"), "D": self.he("E_T_D")}

    def trace(self, kind: str, tracer: str, *args: Any, side: int | None = None) -> None:
        """The step's trace for the job report (journal ``traces``): ``cellctl.report.traces.<tracer>(*args)``;
        a failure is logged, never raised into the step."""
        from cellctl.report.traces import record_trace

        record_trace(self, kind, tracer, args, side)


# == SCAN, PLAN ==========================================================================================


class ScanStep(DrillStepBase):
    """SCAN (paper sec. 4): the workpiece model from the event camera over the scan path (cellctl.vision),
    or — ``scan.method: nominal`` — the configured nominal plate model, labelled as such."""

    kind = "scan"
    timeout_key = "scan_s"
    state = "scanning"
    moves_arm = True

    async def run(self) -> None:
        t0 = time.monotonic()
        if self.job.scan.method == "nominal":
            holes = nominal_holes(self.job.nominal)
            self.running.notes["workpiece_source"] = holes[0].source
            self.running.found = holes
            self.measured = {"source": holes[0].source, "holes": len(holes), "duration_s": 0.0}
            self.trace("scan", "scan_trace", holes, self.job.nominal.B_T_W.matrix)  # job report
            return
        camera = self.ctx.tools.get("camera")
        if camera is None:
            raise RuntimeError("scan: this cell has no camera device driven by the daemon; use scan.method "
                               "'nominal' with a nominal plate model, or configure the camera")
        try:
            from cellctl.vision import scan_workpiece
        except ImportError as exc:
            raise RuntimeError(f"scan: the vision stage is not available in this build ({exc})") from None
        path = [p.matrix for p in (self.job.scan.path or [])]
        if len(path) < 2:
            raise RuntimeError("scan: the job needs scan.path (at least two flange poses B_T_E)")
        cfg = self.ctx.extras["cell"]
        # to the path's first pose (not scanning: a transit), then the scan along the rest of it
        await self.ctx.arm.move_linear(path[0], speed=self.job.scan.transit_speed_m_s, acceleration=0.5)
        model = await scan_workpiece(camera, self.ctx.arm, path[1:], E_T_C=self.he("E_T_C"),
                                     state_latency_s=cfg.robot.state_latency_s, config=cfg.vision,
                                     speed_m_s=self.job.scan.speed_m_s)
        registration: dict[str, Any] = {}
        if self.job.nominal is not None:  # the drawing: hole identities and the plate's x axis
            from cellctl.perception.registration import RegistrationError

            try:
                holes, model, reg = await asyncio.to_thread(holes_registered, model, self.job.nominal)
            except RegistrationError as exc:
                raise RuntimeError(f"scan: the {len(model.holes)} holes found do not fit the job's drawing "
                                   f"(nominal.holes): {exc}") from None
            registration = {"matches": [list(m) for m in reg.matches], "rms_m": round(reg.rms_m, 6),
                            "rotation_std_rad": round(reg.rotation_std_rad, 6),
                            "placed_not_seen": [h.ref for h in holes if h.source == PLACED]}
        else:  # no drawing: the scan's own numbering and axes (see docs/job.md)
            holes = holes_from_model(model)
        self.running.found = holes
        self.running.notes["workpiece_source"] = "vision scan"
        self.running.notes_private["workpiece_model"] = model
        self.measured = {"source": "vision scan", "holes_found": len(getattr(model, "holes", ())),
                         "holes": len(holes), "n_events": int(getattr(model, "n_events", 0)),
                         "plane_rms_m": float(getattr(model, "plane_rms_m", float("nan"))),
                         "registration": registration or None, "duration_s": round(time.monotonic() - t0, 3)}
        self.trace("scan", "scan_trace", holes, getattr(model, "B_T_W", None), model)  # job report


class PlanStep(DrillStepBase):
    """PLAN: which reference holes, in a short path order; a hole outside reach, with poor evidence, or
    whose nutplate holes are all drilled already is skipped with the reason (journalled)."""

    kind = "plan"
    timeout_key = "plan_s"
    state = "planning"

    async def run(self) -> None:
        found: list[PlannedHole] = list(getattr(self.running, "found", []))
        wanted = self.job.holes if self.job.holes is not None else [h.ref for h in found]
        by_ref = {h.ref: h for h in found}
        self.running.holes_by_ref = by_ref
        # pinocchio's model and the IK run in a thread: the loop keeps serving the devices' links
        kin = await asyncio.to_thread(self.ctx.kinematics) if self.ctx.kinematics is not None else None
        sides = [int(s) for s in self.job.nutplate.sides]
        accepted: list[PlannedHole] = []
        skipped: list[dict[str, Any]] = []
        q_seed = np.asarray(self.ctx.arm.state.q, float)
        for ref in wanted:
            h = by_ref.get(ref)
            if h is None:
                skipped.append({"ref": ref, "reason": f"reference hole {ref} was not found (the model has "
                                f"{sorted(by_ref)})"})
                continue
            reason = await asyncio.to_thread(self._reject, h, sides, kin, q_seed)
            rows = {s: self.journal.hole(self.job.workpiece, ref, s) for s in sides}
            todo = [s for s in sides if rows[s] is None or rows[s]["state"] not in ("drilled", "skipped")]
            if reason is None and not todo:
                reason = "its nutplate holes are drilled (or skipped) already: never drilled twice"
            if reason is not None:
                skipped.append({"ref": ref, "reason": reason})
                if rows.get(sides[0]) is None or rows[sides[0]]["state"] not in ("drilled",):
                    self.journal.set_hole(self.job.workpiece, ref, 0, "skipped", reason=reason,
                                          job_id=self.running.job_id, estimate=h.estimate())
                continue
            accepted.append(h)
            self.journal.set_hole(self.job.workpiece, ref, 0, "planned", job_id=self.running.job_id,
                                  estimate=h.estimate())
            for s in todo:
                self.journal.set_hole(self.job.workpiece, ref, s, "planned", job_id=self.running.job_id)
            self.running.todo_sides[ref] = todo
        order = self._short_path(accepted)
        for h in order:
            hole_steps(self.running, h.ref, self.running.todo_sides[h.ref])
        self.running.append("return_home")
        self.running.notes.update(holes_total=len(order), holes_done=0, hole=None,
                                  skipped=len(skipped))
        self.measured = {"order": [h.ref for h in order], "skipped": skipped,
                         "source": self.running.notes.get("workpiece_source")}

    def _reject(self, h: PlannedHole, sides: list[int], kin: Any, q_seed: np.ndarray) -> str | None:
        if h.source != "nominal plate model (no perception)":
            if h.centre_std_m > self.job.max_centre_std_m:
                return (f"poor evidence: centre σ {h.centre_std_m * 1e3:.2f} mm > max_centre_std_m "
                        f"{self.job.max_centre_std_m * 1e3:.2f} mm")
            if h.evidence_events is not None and h.evidence_events < self.job.min_evidence_events:
                return f"poor evidence: {h.evidence_events} events < {self.job.min_evidence_events}"
        if kin is None:
            return None
        for s in sides:
            for above in (self.job.pre_stance_m, self.job.tool_standoff_m):
                try:
                    kin.ik(self.mandrel_pose(s, above, h.B_T_h), q_seed)
                except ValueError as exc:
                    return f"outside reach: no joint solution for the stance of side {s:+d} ({exc})"
        return None

    def _short_path(self, holes: list[PlannedHole]) -> list[PlannedHole]:
        """Greedy nearest neighbour from the flange's current position (a short path for a few holes)."""
        st = self.ctx.arm.state
        here = np.asarray(st.B_T_E[:3, 3] if st is not None else np.zeros(3), float)
        rest, out = list(holes), []
        while rest:
            nxt = min(rest, key=lambda h: float(np.linalg.norm(h.B_T_h[:3, 3] - here)))
            out.append(nxt)
            rest.remove(nxt)
            here = nxt.B_T_h[:3, 3]
        return out


# == per hole: APPROACH, ALIGN ============================================================================


class ApproachStep(DrillStepBase):
    """APPROACH (PBVS): to the hole's stance.  With the servoing stage (``cellctl.control.alignment``)
    and a camera: its ``approach`` to the camera stance; otherwise an IK move (jerk-limited servo stream)
    to the mandrel's pre-stance above the hole — labelled ``method`` in the measured values."""

    kind = "approach"
    timeout_key = "approach_s"
    state = "approaching"
    moves_arm = True

    async def setup(self) -> None:
        self.running.notes["hole"] = self.hole.ref
        self.running.current_hole = self.step.hole

    async def run(self) -> None:
        if self.job.approach.method == "pbvs":
            await self._pbvs()
            return
        t0 = time.monotonic()
        kin = await asyncio.to_thread(self.ctx.kinematics)
        goal = self.mandrel_pose(self.first_side(), self.job.pre_stance_m)
        q = await asyncio.to_thread(kin.ik, goal, np.asarray(self.ctx.arm.state.q, float))
        await self.ctx.arm.servo_to(np.asarray(q, float), velocity_scale=self.running.velocity_scale)
        st = await self.ctx.fresh_state(time.monotonic())
        err = None if st is None else float(np.linalg.norm(st.B_T_E[:3, 3] - goal[:3, 3]))
        self.measured = {"method": "IK move to the mandrel pre-stance (approach.method: ik, no PBVS)",
                         "duration_s": round(time.monotonic() - t0, 3), "position_error_m": err}

    async def _pbvs(self) -> None:
        """PBVS (paper sec. 6.1) to the camera stance, by the servoing stage; the tool points are checked
        to stay in front of the surface."""
        from cellctl.control.alignment import approach

        cfg = self.ctx.extras["cell"]
        kin = await asyncio.to_thread(self.ctx.kinematics)
        B_T_h = self.hole_frame()
        offset = acquisition_offset(self.job, self.ctx.tools)
        if offset:  # IBVS follows: stop short of the stance, ALIGN acquires the hole sweeping onto it
            B_T_h = B_T_h.copy()
            B_T_h[:3, 3] -= B_T_h[:3, 0] * offset
        res = await approach(self.ctx.arm, kin, B_T_h, cfg.servoing.pbvs, E_T_C=self.he("E_T_C"),
                             standoff_m=self.job.approach.camera_standoff_m, tool_frames=self._tool_offsets())
        err = float(np.linalg.norm(res.B_T_E[:3, 3] - res.B_T_E_goal[:3, 3]))
        self.measured = {"method": "PBVS to the camera stance (cellctl.control.alignment.approach)",
                         "camera_standoff_m": self.job.approach.camera_standoff_m, "retargets": res.retargets,
                         "duration_s": round(res.duration_s, 3), "position_error_m": err,
                         "acquire_offset_m": offset,
                         "tool_heights_m": {k: round(v, 4) for k, v in res.tool_heights_m.items()}}


def acquisition_offset(job: Any, tools: dict[str, Any]) -> float:
    """How far short of the camera stance PBVS stops so that ALIGN can acquire the hole in motion (0 when
    no IBVS follows)."""
    if job.align.method != "ibvs" or job.approach.method != "pbvs" or tools.get("camera") is None:
        return 0.0
    return float(job.align.acquire_offset_m)


class AlignStep(DrillStepBase):
    """ALIGN (IBVS, paper sec. 6.2): the hole tracker's error driven to zero; refines the hole's frame.
    Without a camera device and the vision + servoing stages the hole is not aligned: measured
    ``aligned: false`` with the reason, and the plan's estimate is used."""

    kind = "align"
    timeout_key = "align_s"
    state = "aligning"
    moves_arm = True

    async def run(self) -> None:
        why = self._unavailable()
        if why is not None:
            self.measured = {"aligned": False, "reason": why, "estimate_source": self.hole.source}
            self.running.notes["align"] = {"hole": self.hole.ref, "aligned": False, "reason": why}  # live view
            self.set_hole(0, "aligned", reason=f"not aligned by IBVS: {why}")
            return
        await self._ibvs()

    def _unavailable(self) -> str | None:
        if self.job.align.method == "none":
            return "align.method: none in the job (IBVS not run)"
        if self.ctx.tools.get("camera") is None:
            return "no camera device driven by the daemon"
        if self.job.approach.method != "pbvs":
            return "IBVS starts from the camera stance: it needs approach.method pbvs"
        try:
            import cellctl.control.alignment  # noqa: F401
            import cellctl.vision  # noqa: F401
        except ImportError as exc:
            return f"the vision/servoing stage is not available ({exc})"
        return None

    async def _ibvs(self) -> None:
        """The vision layer's hole track (paper sec. 5) fed to the servoing stage's IBVS (paper sec. 6.2);
        the hole centre it measures refines the hole frame used by INSERT's move onto the hole axis."""
        from cellctl.control.alignment import TrackFeed, align, hole_in_base, make_ibvs_law
        from cellctl.vision import TrackFault, track_hole

        cfg = self.ctx.extras["cell"]
        camera = self.ctx.tools["camera"]
        E_T_C = self.he("E_T_C")
        model = self.running.notes_private.get("workpiece_model") or _nominal_model(self.running.found)
        law = make_ibvs_law(cfg.servoing.ibvs, camera.model.K, E_T_C, self.job.approach.camera_standoff_m,
                            self.hole.diameter_m, resolution=tuple(camera.model.resolution))
        spec = self.job.align
        arm = self.ctx.arm
        t0 = time.monotonic()
        step = self.hole_frame()[:3, 0] * acquisition_offset(self.job, self.ctx.tools)
        tries: list[str] = []
        lag = await _stream_current(camera, spec.stream_max_lag_s, spec.stream_wait_s)
        for k in range(spec.acquire_sweeps):
            track = await track_hole(camera, arm, model, hole=self.hole.ref, E_T_C=E_T_C,
                                     state_latency_s=cfg.robot.state_latency_s, config=cfg.vision)
            try:
                # the acquisition sweep (events need motion): onto the stance, then back and forth across it
                sweep = np.asarray(arm.state.B_T_E, float).copy()
                sweep[:3, 3] += step if k % 2 == 0 else -step
                await arm.move_linear(sweep, speed=spec.acquire_speed_m_s, acceleration=0.5)
                try:
                    await track.wait_found(timeout=spec.acquire_timeout_s)
                except TrackFault as exc:  # say what was tried and what the track saw
                    seen = getattr(getattr(track, "engine", None), "counters", None)
                    tries.append(f"sweep {k + 1}: {exc}" + (f" (track counters {seen})" if seen else ""))
                    continue
                t_found = time.monotonic() - t0
                res = await align(arm, TrackFeed(track), law, cfg.servoing.ibvs)
                break
            finally:
                await track.close()
        else:
            raise RuntimeError(f"align: hole {self.hole.ref} not acquired in {spec.acquire_sweeps} sweep(s) of "
                               f"{spec.acquire_offset_m * 1e3:g} mm, each followed by {spec.acquire_timeout_s:g} s "
                               f"(job align.acquire_*): " + "; ".join(tries))
        planned = self.hole.B_T_h
        refined = planned.copy()
        refined[:3, 3] = hole_in_base(res, E_T_C)
        self.running.notes_private[("aligned_B_T_h", self.step.hole)] = refined
        shift = float(np.linalg.norm(refined[:3, 3] - planned[:3, 3]))
        self.measured = {"aligned": bool(res.converged), "reason": res.reason,
                         "error_px": [round(float(v), 3) for v in res.error_px], "error_mm": round(res.error_mm, 4),
                         "depth_m": round(res.depth_m, 5), "duration_s": round(res.duration_s, 3),
                         "correction_m": round(shift, 6), "estimate_source": self.hole.source,
                         "acquired_after_s": round(t_found, 3), "acquire_sweeps": len(tries) + 1,
                         "stream_lag_s": round(lag, 3)}
        self.set_hole(0, "aligned", ibvs_error_mm=round(res.error_mm, 4), ibvs_correction_m=round(shift, 6))
        # the job report's trace and the live view's last alignment error
        self.trace("ibvs", "ibvs_trace", res.trace)
        self.running.notes["align"] = {"hole": self.hole.ref, "aligned": bool(res.converged),
                                       "error_mm": round(res.error_mm, 4), "reason": res.reason}


async def _stream_current(camera: Any, max_lag_s: float, wait_s: float) -> float:
    """Before the acquisition sweep: the camera's stream must be current — its newest events at most
    ``max_lag_s`` old on arrival — or the sweep's events would come too late for the track (a real sensor
    is current at once; a simulator may be rendering seconds behind).  Drains the backlog (stale events
    the track would skip anyway) for at most ``wait_s``; returns the lag seen last, or raises."""
    deadline = time.monotonic() + wait_s
    lag = float("inf")
    while time.monotonic() < deadline:
        batch = await camera.next_batch(timeout=min(0.5, max(0.01, deadline - time.monotonic())))
        if batch is None or not len(batch.events):
            continue
        lag = time.monotonic() - float(batch.events["t_host"][-1])
        if lag <= max_lag_s:
            return lag
    raise RuntimeError(f"align: the camera stream is {lag:.2f} s behind (more than align.stream_max_lag_s = "
                       f"{max_lag_s:g} s after waiting align.stream_wait_s = {wait_s:g} s): the hole cannot be "
                       "acquired on it")


def _nominal_model(holes: list[PlannedHole]) -> Any:
    """A :class:`cellctl.vision.WorkpieceModel` built from the plan's holes (no scan: the nominal model),
    for the hole track's prediction window; its covariances are the nominal model's (none)."""
    from cellctl.vision.model import HoleEstimate, HoleEvidence, WorkpieceModel

    est = []
    for h in holes:
        c = h.B_T_h[:3, 3].copy()
        est.append(HoleEstimate(index=h.ref, centre_B=c, normal_B=h.B_T_h[:3, 2].copy(), diameter_m=h.diameter_m,
                                diameter_std_m=0.0, centre_cov_B=np.eye(3) * max(h.centre_std_m, 1e-4) ** 2,
                                B_T_h=h.B_T_h.copy(), evidence=HoleEvidence(0, 0.0, 0.0, c)))
    first = holes[0].B_T_h  # stands for the plate's pose: the hole track reads only the holes
    return WorkpieceModel(B_T_W=first.copy(), pose_cov=np.eye(6) * 1e-8, holes=tuple(est),
                          plane_normal_B=first[:3, 2].copy(), plane_rms_m=0.0)


# == INSERT, CLAMP, DRILL, RELEASE, EXTRACT ================================================================


class InsertStep(DrillStepBase):
    """INSERT: the split-pin tip onto the hole axis just before the surface (the arm moves with the
    mandrel retracted), then the mandrel extends along the hole axis with the insertion force limit of
    ``process.clamp.insertion_force_limit_n`` given to the drive (a jam → EMCY → fault)."""

    kind = "insert"
    timeout_key = "insert_s"
    state = "inserting"
    safe_point = False

    async def setup(self) -> None:
        il = self.ctx.extras.get("interlock")
        if il is not None and il.engaged():
            raise RuntimeError(f"insert: the tool is not free ({il.tool_state()[1]})")

    async def run(self) -> None:
        t0 = time.monotonic()
        stance = self.mandrel_pose(self.step.side, self.job.tool_standoff_m)
        S_now = (np.asarray(self.ctx.arm.state.B_T_E, float) @ self.he("E_T_S"))[:3, 3]
        S_goal = (stance @ self.he("E_T_S"))[:3, 3]
        axis = self.hole_frame()[:3, 2]
        off_axis = S_now - S_goal - axis * float((S_now - S_goal) @ axis)
        if float(np.linalg.norm(off_axis)) > 0.001:  # from the camera stance: over the hole first, then down
            await self.move_linear(self.mandrel_pose(self.step.side, self.job.pre_stance_m), speed=0.1)
        await self.move_linear(stance, speed=0.05)
        limit = float(self.process.clamp.insertion_force_limit_n)
        res = await self.ctx.mandrel.extend(self.param("insertion_depth_m"), insertion_force_limit_n=limit)
        self.set_hole(0, "inserted", insertion_force_n=round(res.peak_insertion_force_n, 2))
        self.measured = {"position_m": round(res.position_m, 6), "insertion_force_n": round(res.peak_insertion_force_n, 2),
                         "insertion_force_limit_n": limit, "duration_s": round(time.monotonic() - t0, 3)}

    async def safe_exit(self, interrupted: bool) -> None:
        if interrupted:
            await self.ctx.stop_arm("leaving inserting")  # the stance move, if it was still running


class ClampStep(DrillStepBase):
    """CLAMP (two-sided): the pressure foot pushed along the mandrel axis until the target contact force
    read from the arm's wrench (``move_until_contact``: the one arm motion the interlock allows with the
    mandrel extended), then the mandrel expands and retracts against the blind side to the clamp force."""

    kind = "clamp"
    timeout_key = "clamp_s"
    state = "clamping"
    safe_point = False

    async def run(self) -> None:
        t0 = time.monotonic()
        arm = self.ctx.arm
        foot = self.param("pressure_foot_force_n")
        z = np.asarray(arm.state.B_T_E[:3, 2], float)
        await arm.zero_force_sensor()
        twist = np.concatenate([z * self.job.foot_speed_m_s, np.zeros(3)])
        await arm.move_until_contact(twist, foot)
        st = await self.ctx.fresh_state(time.monotonic())
        foot_measured = float(-np.asarray(st.tcp_force[:3]) @ z) if st is not None else float("nan")
        await self.ctx.mandrel.expand()
        clamp = await self.ctx.mandrel.clamp(self.param("clamp_force_n"))
        self.set_hole(0, "clamped", pressure_foot_force_n=round(foot_measured, 2), clamp_force_n=round(clamp, 1))
        self.measured = {"pressure_foot_target_n": foot, "pressure_foot_force_n": round(foot_measured, 2),
                         "clamp_force_n": round(clamp, 1), "duration_s": round(time.monotonic() - t0, 3)}

    async def safe_exit(self, interrupted: bool) -> None:
        if interrupted:
            await self.ctx.stop_arm("leaving clamping")  # end the pressure-foot push where it is


class DrillStep(DrillStepBase):
    """DRILL one nutplate hole: spindle up to speed, feed to depth watching current and thrust (stall,
    breakthrough), feed back, spindle off — the drill unit's cycle (cellctl.drivers.drill).  The hole's
    row says ``drilling`` before the spindle starts and ``drilled`` after; a hole drilled is never drilled
    again, a hole interrupted is ``needs_inspection``.  Every exit stops the feed, backs it out and stops
    the spindle first."""

    kind = "drill"
    timeout_key = "drill_s"
    state = "drilling"
    safe_point = False

    def __init__(self, step: Any, ctx: Any):
        super().__init__(step, ctx)
        self._spindle_may_run = False

    async def setup(self) -> None:
        row = self.hole_row(self.step.side)
        self._skip = None
        if row is not None and row["state"] in ("drilled", "needs_inspection", "skipped"):
            self._skip = f"nutplate hole is {row['state']}: not drilled (never twice)"
            return
        il = self.ctx.extras.get("interlock")
        if il is not None:
            il.check_spindle()  # the cell must be clamped (the driver checks again)

    async def run(self) -> None:
        if self._skip is not None:
            self.measured = {"skipped": self._skip}
            return
        t0 = time.monotonic()
        self.set_hole(self.step.side, "drilling")  # before the spindle starts: a crash now → needs_inspection
        self._spindle_may_run = True
        from cellctl.report.live import drill_load_feed

        async with drill_load_feed(self.ctx, self.step):  # the live view's drill load, while it drills
            res = await self.ctx.drill.drill(self.param("depth_m"), self.param("feed_rate_m_s"),
                                             self.param("spindle_speed_rpm"))
        self._spindle_may_run = False
        m = {"breakthrough": res.breakthrough, "breakthrough_depth_m": res.breakthrough_depth_m,
             "depth_reached_m": round(res.depth_reached_m, 6), "peak_thrust_n": round(res.peak_thrust_n, 2),
             "peak_current_a": round(res.peak_current_a, 3), "cycle_s": round(res.duration_s, 3),
             "feed_s": round(res.feed_s, 3)}
        if res.breakthrough:
            self.set_hole(self.step.side, "drilled", **m)
        else:
            self.set_hole(self.step.side, "needs_inspection", reason="no breakthrough detected", **m)
        done = sum(1 for r in self.journal.holes(self.job.workpiece) if r["side"] != 0 and r["state"] == "drilled")
        self.running.notes["nutplates_drilled"] = done
        self.measured = {**m, "duration_s": round(time.monotonic() - t0, 3)}
        # the job report's drill curves and the live view's last load
        self.trace("drill", "drill_trace", res, side=self.step.side)
        self.running.notes["drill_load"] = {"hole": self.hole.ref, "side": self.step.side,
                                            "peak_thrust_n": m["peak_thrust_n"], "peak_current_a": m["peak_current_a"]}

    async def safe_exit(self, interrupted: bool) -> None:
        if not interrupted:
            return
        try:
            await self.ctx.drill.stop()  # spindle off, feed home — before anything else
        finally:
            if self._spindle_may_run:
                self.set_hole(self.step.side, "needs_inspection", reason="drilling interrupted")


class ReleaseStep(DrillStepBase):
    """RELEASE: clamp force to zero, expander collapsed (the mandrel stays in the hole)."""

    kind = "release"
    timeout_key = "release_s"
    state = "releasing"
    safe_point = False

    async def run(self) -> None:
        await self.ctx.mandrel.release()
        self.set_hole(0, "inserted")


class ExtractStep(DrillStepBase):
    """EXTRACT: the mandrel retracts out of the hole (expander collapsed first, by RELEASE)."""

    kind = "extract"
    timeout_key = "extract_s"
    state = "extracting"
    safe_point = False

    async def run(self) -> None:
        res = await self.ctx.mandrel.retract()
        self.set_hole(0, "aligned")
        self.measured = {"position_m": round(res.position_m, 6)}


# == ROTATE, RETRACT, HOME ================================================================================


class RotateStep(DrillStepBase):
    """Between the two nutplate holes: back off along the hole axis, rotate about the mandrel axis (the
    configured angle) so the drill comes over the other nutplate hole."""

    kind = "rotate"
    timeout_key = "rotate_s"
    state = "rotating"
    moves_arm = True

    async def run(self) -> None:
        t0 = time.monotonic()
        back = self.job.tool_standoff_m + 0.004
        here = np.asarray(self.ctx.arm.state.B_T_E, float)
        backed = here.copy()
        backed[:3, 3] -= here[:3, 2] * (back - self._gap(here))
        await self.move_linear(backed, speed=0.05)
        # the rotation about the mandrel axis as a joint move seeded half a turn away on the last joint (a
        # Cartesian move by π has no unique interpolation); IK keeps S on the hole axis
        target = self.mandrel_pose(self.step.side, back)
        q = np.asarray(self.ctx.arm.state.q, float)
        turn = self.rotation_for(self.step.side) - self.rotation_for(-self.step.side)
        seed = q.copy()
        seed[5] += turn if abs(q[5] + turn) < abs(q[5] - turn) else -turn
        kin = await asyncio.to_thread(self.ctx.kinematics)
        q_goal = np.asarray(await asyncio.to_thread(kin.ik, target, seed), float)
        await self.ctx.arm.servo_to(q_goal, velocity_scale=self.running.velocity_scale)
        st = await self.ctx.fresh_state(time.monotonic())
        err = None if st is None else float(np.linalg.norm(st.B_T_E[:3, 3] - target[:3, 3]))
        self.measured = {"rotation_rad": round(float(q_goal[5] - q[5]), 6), "position_error_m": err,
                         "duration_s": round(time.monotonic() - t0, 3)}

    def _gap(self, B_T_E: np.ndarray) -> float:
        """The split-pin tip's distance before the hole's surface along the hole axis (negative: pressed in)."""
        S = (B_T_E @ self.he("E_T_S"))[:3, 3]
        h = self.hole_frame()
        return float(-(S - h[:3, 3]) @ h[:3, 2])


class RetractStep(RotateStep):
    """RETRACT: back off along −z_h to the pre-stance (clamp released and mandrel out already)."""

    kind = "retract"
    timeout_key = "retract_s"
    state = "retracting"
    moves_arm = True

    async def run(self) -> None:
        t0 = time.monotonic()
        here = np.asarray(self.ctx.arm.state.B_T_E, float)
        goal = here.copy()
        goal[:3, 3] -= here[:3, 2] * (self.job.pre_stance_m - self._gap(here))
        await self.move_linear(goal, speed=0.1)
        sides = self.running.todo_sides.get(self.hole.ref, [])
        states = [(self.hole_row(s) or {}).get("state") for s in sides]
        if states and all(s == "drilled" for s in states):
            self.set_hole(0, "drilled")
        self.running.notes["holes_done"] = int(self.running.notes.get("holes_done", 0)) + 1
        self.measured = {"nutplates": dict(zip([f"{s:+d}" for s in sides], states)),
                         "duration_s": round(time.monotonic() - t0, 3)}


class ReturnHomeStep(HomeStep):
    """HOME at the end of the job (``robot.home_q``), as the operator's ``home`` does."""

    kind = "return_home"
    timeout_key = "home_s"
    state = "returning"

    async def setup(self) -> None:
        self.ctx.job.notes["hole"] = None


DRILL_STEPS = StepKinds([ScanStep, PlanStep, ApproachStep, AlignStep, InsertStep, ClampStep, DrillStep,
                         ReleaseStep, ExtractStep, RotateStep, RetractStep, ReturnHomeStep])


async def unwind_tool(ctx: Any, why: str) -> None:
    """Make the tool safe so the arm may move again, in order: drill stopped (feed back, spindle off),
    clamp released (expander collapsed), mandrel out.  Used by ``stopping`` and ``fault``."""
    drill, mandrel = ctx.tools.get("drill"), ctx.tools.get("mandrel")
    if drill is not None:
        # the clamp is held until the drill is known stopped and home: a unit that does not answer may still
        # have its spindle turning or its bit in the hole (its own comm watchdog stops the spindle, not the
        # arm's way out).  The fault matrix found the old code releasing the clamp with the drill unknown.
        if not drill.health.connected:
            raise RuntimeError("the drill unit does not answer: its spindle and feed are not known to be "
                               "stopped and home, so the clamp is held; once it answers again (reset), "
                               "`cellctl unwind` takes the tool out")
        try:
            await drill.stop()  # spindle off, feed home (after a unit fault too: it waits for the safe state)
        except Exception as exc:  # noqa: BLE001 — said to the operator, the clamp held
            raise RuntimeError(f"the drill unit did not reach its safe state ({exc}): the clamp is held; once "
                               "the unit answers again (reset), `cellctl unwind` takes the tool out") from exc
    if mandrel is None or not mandrel.health.connected or mandrel.health.fault:
        raise RuntimeError("the mandrel unit is not usable: the tool may still be in the hole")
    st = mandrel.status()
    if st is not None and (not st.collapsed or st.clamp_force_n > 5.0):
        await mandrel.release()
    st = mandrel.status()
    if st is not None and st.position_m > 0.0003:
        await mandrel.retract()
    ctx.log.info("tool made safe", why=why)


#: the tool part of one nutplate hole's cycle (INSERT … EXTRACT): where a resume with the tool in the hole
#: restarts or goes on
_TOOL_KINDS = ("insert", "clamp", "drill", "release", "extract")


async def resume_tool_cycle(ctx: Any, running: Any) -> str:
    """Before a paused job resumes with the tool in the hole — a robot safety stop came while the tool was
    in it, the only way the job can be held there (an operator pause waits for a safe point) — take the
    tool out with the arm still (:func:`unwind_tool`), then set the cursor: back to the nutplate hole's
    INSERT when it was not drilled yet (the insertion and the clamping are redone: the arm has not moved,
    the interlock held it), or past its EXTRACT when it was drilled or its drilling was interrupted (that
    hole is ``needs_inspection`` and is never drilled again).  Returns what was done, for the operator."""
    await unwind_tool(ctx, "resume with the tool in the hole")
    steps, i = running.steps, running.cursor
    if i >= len(steps) or steps[i].kind not in _TOOL_KINDS:
        return "tool taken out of the hole; the job goes on at its interrupted step"
    cur = steps[i]
    first = i
    while first > 0 and steps[first - 1].kind in _TOOL_KINDS[:_TOOL_KINDS.index(steps[first].kind)] \
            and steps[first - 1].hole == cur.hole and getattr(steps[first - 1], "side", None) == getattr(cur, "side", None):
        first -= 1
    last = i
    while last + 1 < len(steps) and steps[last + 1].kind in _TOOL_KINDS[_TOOL_KINDS.index(steps[last].kind) + 1:] \
            and steps[last + 1].hole == cur.hole:
        last += 1
    journal, spec = ctx.extras["journal"], running.spec
    row = journal.hole(spec.workpiece, cur.hole, cur.side) if getattr(cur, "side", None) is not None else None
    if row is not None and row["state"] in ("drilled", "needs_inspection", "skipped"):
        running.cursor = last + 1
        return (f"tool taken out of the hole; nutplate hole {cur.hole}{cur.side:+d} is {row['state']}: the job goes on "
                f"after its extraction (step {last + 1})")
    running.cursor = first
    return (f"tool taken out of the hole; nutplate hole {cur.hole}{cur.side:+d} not drilled yet: its insertion is "
            f"redone (step {first})")
