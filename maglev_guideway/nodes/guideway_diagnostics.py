"""The guideway node's report: the counters and timing figures of its summary (``stats``) and
its ``/diagnostics`` (level, message, values), as a mixin of :class:`~.guideway_node.GuidewayNode`.

Level: ERROR when the run ended with an error (``lockstep.max_rejections``) or the recording
failed; WARN while waiting in lockstep longer than ``lockstep.timeout_s``, while more than one
node publishes the loads (two controllers answering the same requests), or when messages were
rejected since the last report (not over the node's lifetime: one bad message does not
leave the node in WARN, and ``~/reset`` starts the count again); else OK.

Publishers of the loads: only those whose QoS can deliver to the node's reliable subscription
count (``load_publishers``; a best-effort one never can, DDS does not even match it); the others
are ``load_publishers_incompatible``, named with the reason in the waiting messages, so that a
``ros2 topic pub --qos-reliability best_effort`` is neither "a publisher matched" nor a second
controller.

Realtime: ``lateness_p99_ms``, ``published`` and ``realtime_scheduling`` (what the loop's thread
got of ``realtime.thread_priority``: :func:`.common.enter_realtime_scheduling`).

Recording: ``recording_ok``, ``recording_queued`` (messages handed to the bag writer that it has
not written yet, in the node's batch, the pipe and the writer process: a backlog that grows is
memory that grows) and ``recording_dropped``.
"""
from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .common import deliverable_publishers, guarded, ns_to_stamp, publishers_text
from .guideway_core import REJECT_REASONS


class GuidewayDiagnostics:
    """Summary and diagnostics of the guideway node (uses the node's counters and state)."""

    def stats(self) -> dict[str, Any]:
        """Counters and timing figures (diagnostics and the JSON summary)."""
        c = self.counters
        steps = c["steps"]
        wall = self._run_clock.wall if steps else 0.0
        lat = self._lateness
        out: dict[str, Any] = {
            "mode": self.mode, "steps": steps, "sim_time_s": self.sim.time, "wall_time_s": wall,
            "steps_per_s": steps / wall if wall > 0 else float("nan"),
            "real_time_factor": self.sim.time / wall if wall > 0 else float("nan"),
            "paused": self.paused, "rejected": c["rejected"],
            "rejected_by_reason": {r: c[f"rejected.{r}"] for r in REJECT_REASONS if c[f"rejected.{r}"]},
            "stale_dropped": c["stale_dropped"], "accepted": c["accepted"], "held_steps": c["held_steps"],
            "strong_steps": c["strong_steps"], "plans": c["plans"], "plan_steps": c["plan_steps"],
            "predictions": c["predictions"],
            "resent_requests": c["resent_requests"], "overruns": c["overruns"],
            "skipped_steps": c["skipped_steps"], "load_timeouts": c["load_timeouts"], "resets": c["resets"],
        }
        if self.mode == "realtime":
            behind = 0 if self.paused or not steps else self.schedule.behind(self.sim.k)
            expected = steps + c["skipped_steps"] + behind
            out.update(published=c["published"], expected_steps=expected, late_loads=c["late_loads"],
                       forecasts=c["forecasts"],
                       published_fraction=c["published"] / expected if expected else float("nan"),
                       lateness_p50_ms=lat.percentile(50) * 1e3, lateness_p99_ms=lat.percentile(99) * 1e3,
                       lateness_max_ms=(lat.max * 1e3 if lat.count else float("nan")),
                       lateness_by_minute=lat.by_period(), realtime_scheduling=self.realtime_scheduling)
            if self._rt_cpu_start is not None and steps:    # the loop's thread: steps and callbacks
                out["realtime_cpu_us_per_step"] = 1e6 * (time.thread_time() - self._rt_cpu_start) / steps
            if len(self._rt_strong_cpu) == 2 and self._rt_strong_cpu[1][0] > self._rt_strong_cpu[0][0]:
                # from the first strong step to the latest: the loop while a forecasting controller is on
                (k0, c0), (k1, c1) = self._rt_strong_cpu
                out["strong_cpu_us_per_step"] = 1e6 * (c1 - c0) / (k1 - k0)
        if self._cb_count:
            out["loads_callback_us"] = 1e6 * self._cb_time / self._cb_count
        if steps and self.mode == "lockstep":
            out["step_to_request_us"] = 1e6 * self._request_time / steps
        out["process_cpu_us_per_step"] = self._run_clock.cpu_us_per_step(steps)
        out["error"] = self.failure
        if self.recorder is not None:
            out.update(self.recorder.summary())
        out["probe_peaks"] = {name: {"max_m": p[0], "max_at_s": p[1], "min_m": p[2], "min_at_s": p[3]}
                              for name, p in self._peaks.items()}
        return out

    @guarded
    def _publish_diagnostics(self) -> None:
        with self._lock:
            s = self.stats()
            now = time.monotonic()
            prev_wall, prev_steps, prev_sim = self._diag_prev
            self._diag_prev = (now, s["steps"], self.sim.time)
            waited = now - self._request_wall if self.mode == "lockstep" else 0.0
            rejected_before, self._rejected_reported = self._rejected_reported, s["rejected"]
        controllers, incompatible, why = deliverable_publishers(self, [self.sub_loads])
        span = max(now - prev_wall, 1e-9)
        rate = (s["steps"] - prev_steps) / span
        rtf = (self.sim.time - prev_sim) / span
        level, message = DiagnosticStatus.OK, f"{self.mode}: stepping"
        if self.failure is not None:
            level, message = DiagnosticStatus.ERROR, self.failure
        elif self.recorder is not None and not self.recorder.ok:
            level, message = DiagnosticStatus.ERROR, f"recording failed: {self.recorder.error}"
        elif s["paused"]:
            message = f"{self.mode}: paused"
        elif self.mode == "lockstep" and waited >= self.cfg["lockstep.timeout_s"]:
            level, message = DiagnosticStatus.WARN, (f"lockstep: waiting {waited:.1f} s for loads "
                                                     f"({publishers_text(controllers, incompatible, why)})")
        elif controllers > 1:
            # two controllers answering the same requests: lockstep takes whichever answer comes
            # first for each step, so the run depends on timing
            level, message = DiagnosticStatus.WARN, (f"{controllers} publishers of {self.sub_loads.topic_name}: "
                                                     "two controllers answer the same requests")
            self._log.log(self, "warn", "controllers", message + "; each step takes the first answer that arrives")
        elif s["rejected"] > rejected_before:
            level, message = DiagnosticStatus.WARN, (f"{self.mode}: {s['rejected'] - rejected_before} "
                                                     "message(s) rejected since the last report")
        values = {
            "mode": self.mode, "load_publishers": controllers, "load_publishers_incompatible": incompatible,
            "steps": s["steps"], "sim_time_s": f"{self.sim.time:.6f}",
            "steps_per_s": f"{rate:.1f}", "real_time_factor": f"{rtf:.3f}", "overruns": s["overruns"],
            "skipped_steps": s["skipped_steps"], "rejected": s["rejected"], "stale_dropped": s["stale_dropped"],
            "held_steps": s["held_steps"], "load_timeouts": s["load_timeouts"], "waiting_s": f"{waited:.3f}",
            "paused": s["paused"], "resent_requests": s["resent_requests"],
        }
        for reason in REJECT_REASONS:
            values[f"rejected.{reason}"] = self.counters[f"rejected.{reason}"]
        if self.recorder is not None:
            writer = self.recorder.writer.status()
            values.update(recording_ok=writer.ok, recording_queued=writer.queued, recording_dropped=writer.dropped)
        if self.mode == "realtime":
            values["lateness_p99_ms"] = f"{s['lateness_p99_ms']:.3f}"
            values["published"] = s["published"]
            values["realtime_scheduling"] = s["realtime_scheduling"]
        status = DiagnosticStatus(level=level, name=f"{self.get_name()}: simulation", message=message,
                                  hardware_id=self.get_fully_qualified_name(),
                                  values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        stamp_ns = (self._t_ns(self.sim.k) if self.mode == "lockstep"
                    else self.get_clock().now().nanoseconds)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = ns_to_stamp(stamp_ns)
        self.pub_diag.publish(msg)
        if self.recorder is not None:
            self.recorder.write("/diagnostics", msg, stamp_ns)

    def exit_code(self) -> int:
        """The process's exit status: 1 if the run ended with an error (:attr:`failure`) or its
        recording failed, else 0."""
        return 1 if self.failure is not None or (self.recorder is not None and not self.recorder.ok) else 0
