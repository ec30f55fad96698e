"""The suction gripper and its execution protocol (`GripperConfig`), and what one executed grasp did
(`GraspOutcome`): plain configs, free of pybullet, so that evaluation and manifests read them without the
simulator (sim/execute.py executes them)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Reason = Literal["no_contact", "table_contact", "side_contact", "edge_contact", "dropped"]
REASON_TEXT = {
    "no_contact": "no contact (the guarded move reached 2 cm past x without touching anything)",
    "table_contact": "table contact (the cup touched the table first)",
    "side_contact": "side contact (the contact normal is more than the allowed angle away from -d)",
    "edge_contact": "edge contact (the cup's rim met an object but its centre is off the face: no seal)",
    "dropped": "dropped (the object did not rise 5 cm or was not held after the hold time)",
}


class GripperConfig(BaseModel):
    """The suction gripper and the execution protocol; the defaults are docs/EXECUTION.md's numbers.

    Every value is finite and bounded: a gripper larger than the workspace, or a lift or hold that
    simulates for minutes, is a mistake, not a protocol."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    cup_radius: float = Field(
        0.0075, gt=0, le=0.05, description="suction cup radius, m (the thinnest faces are 2 cm wide)"
    )
    cup_length: float = Field(0.03, gt=0, le=0.5, description="cup cylinder length, m")
    pregrasp: float = Field(0.10, gt=0, le=1.0, description="pre-grasp distance back along -d, m")
    overshoot: float = Field(0.02, ge=0, le=0.2, description="the guarded move stops this far past x, m")
    contact_tolerance: float = Field(2e-4, gt=0, le=0.01, description="clearance that counts as contact, m")
    min_step: float = Field(2e-4, gt=0, le=0.01, description="smallest guarded-move step, m")
    max_normal_angle_deg: float = Field(20.0, ge=0, le=90, description="contact normal vs -d for suction")
    seal_depth: float = Field(0.005, gt=0, le=0.05, description="the face must lie within this of the cup centre, m")
    suction_force: float = Field(50.0, gt=0, le=1e4, description="maximum force of the suction constraint, N")
    lift: float = Field(0.10, gt=0, le=1.0, description="lift distance, straight up, m")
    lift_time: float = Field(0.5, gt=0, le=10.0, description="simulated time of the lift, s")
    hold_time: float = Field(1.0, ge=0, le=10.0, description="simulated time held after the lift, s")
    min_rise: float = Field(0.05, gt=0, le=1.0, description="success: the object's rise, m")
    hold_tolerance: float = Field(0.01, gt=0, le=0.1, description="success: drift from the attach pose, m")

    @model_validator(mode="after")
    def _rise_within_lift(self) -> GripperConfig:
        if self.min_rise > self.lift:
            raise ValueError(f"min_rise {self.min_rise} m exceeds lift {self.lift} m: no grasp could succeed")
        return self


class GraspOutcome(BaseModel):
    """What one executed grasp did."""

    model_config = ConfigDict(extra="forbid")

    success: bool
    reason: Reason | None = Field(None, description="why it failed; None on success")
    object_slot: int | None = Field(None, description="slot of the object touched (lifted on success)")
    object_name: str | None = None
    contact_point: list[float] | None = Field(None, description="world point of first contact, m")
    contact_normal: list[float] | None = Field(None, description="surface normal there (out of the body)")
    normal_angle_deg: float | None = Field(None, description="angle between the contact normal and -d")
    travel: float = Field(description="distance the guarded move covered from the pre-grasp, m")
    rise: float | None = Field(None, description="how far the object's centre of mass rose, m")
