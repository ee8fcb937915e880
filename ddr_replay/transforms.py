"""Transform lookups over recorded /tf and /tf_static, with tf2's conventions.

``lookup(target, source, t)`` returns the transform that maps points expressed in ``source`` into
``target`` (tf2's ``lookupTransform(target, source, t)``): ``p_target = R p_source + t``. Static
transforms hold at all times; dynamic ones are interpolated (linear translation, slerp rotation) and
never extrapolated beyond a small tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddr_replay import geometry
from ddr_replay.errors import TransformError
from ddr_replay.records import TransformSamples

EXTRAPOLATION_TOLERANCE_NS = 50_000_000  # a lookup this close past the last sample takes the last sample


@dataclass(frozen=True)
class _Edge:
    parent: str
    t_ns: np.ndarray  # (k,) sorted; empty for a static edge
    translation: np.ndarray  # (k, 3)
    rotation: np.ndarray  # (k, 4)
    static: bool


class TransformBuffer:
    def __init__(self, transforms: TransformSamples | None = None) -> None:
        self._edges: dict[str, _Edge] = {}  # child -> edge to its parent
        if transforms is not None and len(transforms):
            self._load(transforms)

    @classmethod
    def from_static(cls, items: list[tuple[str, str, np.ndarray, np.ndarray]]) -> TransformBuffer:
        """(parent, child, translation, quaternion) items, like static_transform_publisher's."""
        buf = cls()
        for parent, child, t, q in items:
            buf.set_static(parent, child, t, q)
        return buf

    def set_static(self, parent: str, child: str, translation, rotation) -> None:
        self._edges[child.lstrip("/")] = _Edge(
            parent.lstrip("/"),
            np.zeros(0, np.int64),
            np.asarray(translation, float).reshape(1, 3),
            geometry.normalize(np.asarray(rotation, float).reshape(1, 4)),
            True,
        )

    def _load(self, tf: TransformSamples) -> None:
        parents = np.array([p.lstrip("/") for p in tf.frame_id], dtype=object)
        children = np.array([c.lstrip("/") for c in tf.child_frame_id], dtype=object)
        for child in sorted(set(children)):
            rows = np.flatnonzero(children == child)
            static_rows = rows[tf.is_static[rows]]
            if static_rows.size:
                last = static_rows[-1]  # a latched topic re-sends the same transform; the last one holds
                self.set_static(parents[last], child, tf.translation[last], tf.rotation[last])
                continue
            parent = parents[rows[-1]]
            rows = rows[parents[rows] == parent]
            order = np.argsort(tf.t_ns[rows], kind="stable")
            rows = rows[order]
            self._edges[child] = _Edge(parent, tf.t_ns[rows], tf.translation[rows], tf.rotation[rows], False)

    @property
    def frames(self) -> set[str]:
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def parent(self, frame: str) -> str | None:
        edge = self._edges.get(frame.lstrip("/"))
        return edge.parent if edge else None

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self._edges:
            chain.append(self._edges[chain[-1]].parent)
            if len(chain) > 1000:
                raise TransformError(f"TF tree has a loop through {frame}")
        return chain

    def _edge_at(self, child: str, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e = self._edges[child]
        n = t_ns.shape[0]
        if e.static:
            return np.repeat(e.translation, n, axis=0), np.repeat(e.rotation, n, axis=0)
        lo, hi = e.t_ns[0], e.t_ns[-1]
        bad = (t_ns < lo - EXTRAPOLATION_TOLERANCE_NS) | (t_ns > hi + EXTRAPOLATION_TOLERANCE_NS)
        if np.any(bad):
            t_bad = int(t_ns[np.flatnonzero(bad)[0]])
            raise TransformError(
                f"transform {e.parent} -> {child} is not known at t = {t_bad} ns "
                f"(recorded from {int(lo)} to {int(hi)} ns)"
            )
        if e.t_ns.size == 1:
            return np.repeat(e.translation, n, axis=0), np.repeat(e.rotation, n, axis=0)
        tc = np.clip(t_ns, lo, hi)
        j = np.clip(np.searchsorted(e.t_ns, tc, side="right") - 1, 0, e.t_ns.size - 2)
        span = (e.t_ns[j + 1] - e.t_ns[j]).astype(float)
        s = np.where(span > 0, (tc - e.t_ns[j]) / np.where(span > 0, span, 1.0), 0.0)
        trans = e.translation[j] + s[:, None] * (e.translation[j + 1] - e.translation[j])
        rot = geometry.slerp(e.rotation[j], e.rotation[j + 1], s)
        return trans, rot

    def _to_root(self, frame: str, chain: list[str], t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Transform root <- frame along ``chain`` (frame first)."""
        n = t_ns.shape[0]
        trans = np.zeros((n, 3))
        rot = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        for child in chain[:-1]:  # compose parent <- child, walking up
            t_e, q_e = self._edge_at(child, t_ns)
            trans = geometry.rotate(q_e, trans) + t_e
            rot = geometry.multiply(q_e, rot)
        return trans, rot

    def lookup(self, target: str, source: str, t_ns: int | np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(translation, quaternion) of target <- source at ``t_ns`` (scalar or array; None: latest)."""
        target, source = target.lstrip("/"), source.lstrip("/")
        scalar = t_ns is None or np.ndim(t_ns) == 0
        if t_ns is None:
            t_ns = self._latest()
        times = np.atleast_1d(np.asarray(t_ns, dtype=np.int64))
        if target == source:
            trans, rot = np.zeros((times.size, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (times.size, 1))
        else:
            up_s, up_t = self._chain(source), self._chain(target)
            if up_s[-1] != up_t[-1]:
                known = ", ".join(sorted(self.frames)) or "none"
                raise TransformError(f"no transform between {target} and {source} (frames: {known})")
            common = next(f for f in up_s if f in up_t)
            chain_s = up_s[: up_s.index(common) + 1]
            chain_t = up_t[: up_t.index(common) + 1]
            t_cs, q_cs = self._to_root(source, chain_s, times)  # common <- source
            t_ct, q_ct = self._to_root(target, chain_t, times)  # common <- target
            q_tc = geometry.conjugate(q_ct)
            rot = geometry.multiply(q_tc, q_cs)
            trans = geometry.rotate(q_tc, t_cs - t_ct)
        return (trans[0], rot[0]) if scalar else (trans, rot)

    def trajectory(self, parent: str, child: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stamps ns, translations, quaternions) of ``child`` in ``parent`` through the TF tree.

        Sampled at the recorded stamps of the chain's densest dynamic transform, inside the span where
        every dynamic transform of the chain is known (the others interpolated, never extrapolated)."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        for frame in (parent, child):
            if frame not in self.frames:
                known = ", ".join(sorted(self.frames)) or "none"
                raise TransformError(f"frame {frame!r} is not in the TF tree (frames: {known})")
        up_c, up_p = self._chain(child), self._chain(parent)
        if up_c[-1] != up_p[-1]:
            raise TransformError(f"no transform between {parent} and {child}: they are in separate TF trees")
        common = next(f for f in up_c if f in up_p)
        edges = [self._edges[f] for f in up_c[: up_c.index(common)] + up_p[: up_p.index(common)]]
        dynamic = [e for e in edges if not e.static and e.t_ns.size]
        if not dynamic:
            raise TransformError(f"the chain {parent} -> {child} is static: one pose, no trajectory")
        lo = max(int(e.t_ns[0]) for e in dynamic)
        hi = min(int(e.t_ns[-1]) for e in dynamic)
        densest = max(dynamic, key=lambda e: e.t_ns.size)
        stamps = densest.t_ns[(densest.t_ns >= lo) & (densest.t_ns <= hi)]
        stamps = stamps[np.concatenate([[True], np.diff(stamps) > 0])] if stamps.size else stamps
        if stamps.size == 0:
            raise TransformError(f"the transforms of the chain {parent} -> {child} never overlap in time")
        trans, rot = self.lookup(parent, child, stamps)
        return stamps, trans, rot

    def _latest(self) -> int:
        ends = [int(e.t_ns[-1]) for e in self._edges.values() if not e.static and e.t_ns.size]
        return min(ends) if ends else 0
