"""Frame + prompts → labelled object clouds: a backend's masks through the cloud core.

:class:`Perception` is what ``segmentation_node`` runs for its standing prompts and for every
``segment_objects`` request, and what the benches time.  It never raises for a prompt that matches nothing:
the result's ``message`` says which prompts matched nothing and why (and which objects were seen but could not
be measured); bad frames raise ``ContactError(SENSOR_DATA_INVALID)`` from :func:`~.cloud.check_frame`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from contact_common.errors import ContactError
from contact_perception.core.backend import Backend
from contact_perception.core.cloud import (
    CloudParams,
    ObjectCloudData,
    Region,
    RgbdFrame,
    StageTimer,
    check_frame,
    mask_to_cloud,
)
from contact_perception.core.prompts import ALL, PART_WORDS, parse_prompt


@dataclass
class LabelledCloud:
    id: str
    label: str
    prompt: str
    score: float
    cloud: ObjectCloudData
    region: Region  # the backend's mask


@dataclass
class PerceptionResult:
    objects: list[LabelledCloud] = field(default_factory=list)
    unmatched: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    timer: StageTimer = field(default_factory=StageTimer)

    @property
    def message(self) -> str:
        parts = []
        if self.objects:
            parts.append(f"{len(self.objects)} object(s): " + ", ".join(f"{o.label!r}" for o in self.objects))
        else:
            parts.append("no objects")
        parts += [f"no match for {p!r}: {why}" for p, why in self.unmatched.items()]
        parts += self.notes
        return "; ".join(parts)


class Perception:
    def __init__(self, backend: Backend, cloud: CloudParams = CloudParams()) -> None:  # noqa: B008 - frozen
        self.backend = backend
        self.cloud = cloud

    def run(self, frame: RgbdFrame, prompts: Sequence[str], max_per_prompt: int = 1) -> PerceptionResult:
        result = PerceptionResult()
        texts = [p.strip() for p in prompts if p.strip()]
        if not texts:
            raise ContactError("INVALID_INPUT", f"no prompts given (and no standing prompts); use {ALL!r} for all")
        check_frame(frame.rgb, frame.depth_m, frame.intrinsics, frame.segmentation)
        waiting = self.backend.not_ready()
        if waiting:
            raise ContactError("NOT_READY", f"{self.backend.name} backend: {waiting}")
        parsed = [parse_prompt(t) for t in dict.fromkeys(texts)]
        with result.timer("total"):
            seg = self.backend.segment(frame, parsed, max(1, int(max_per_prompt)), result.timer)
            result.unmatched.update(seg.unmatched)
            result.notes += seg.notes
            used: dict[str, int] = {}
            measured: set[str] = set()
            # A part (a door, a handle) is not completed: its hidden half lies in the body it belongs to, and a
            # mirrored door grew a back face inside the microwave that the grasp then reached for.
            as_seen = replace(self.cloud, completion="none")
            parts = {p.text for p in parsed if not p.everything and set(p.words) & PART_WORDS}
            for det in seg.detections:
                params = as_seen if det.prompt in parts else self.cloud
                cloud, why = mask_to_cloud(frame, det.region, params, result.timer)
                if cloud is None:
                    result.notes.append(f"{det.label!r} ({det.key}) seen but not measurable: {why}")
                    continue
                n = used.get(det.key, 0)
                used[det.key] = n + 1
                ident = det.key if n == 0 else f"{det.key}#{n}"
                result.objects.append(LabelledCloud(ident, det.label, det.prompt, det.score, cloud, det.region))
                measured.add(det.prompt)
            for det in seg.detections:
                if det.prompt not in measured and det.prompt not in result.unmatched and det.prompt != ALL:
                    result.unmatched[det.prompt] = "every match was too small or had no valid depth"
        return result
