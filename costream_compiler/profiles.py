"""Profile libraries and platform calibrations (paper, Appendix "Controller and guard profiles").

``profiles/controller_profiles.yaml`` and ``profiles/guard_profiles.yaml`` are symbolic
(modes, compliant axes, low/medium/high levels). ``profiles/platforms/<id>.yaml`` maps each
level to numbers for one robot, with hardware limits and a safety margin. Loading checks
every calibrated number against ``safety_margin × hardware limit``.
"""

import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, ValidationError, model_validator

from costream_compiler.data import data_dir
from costream_compiler.schema.common import (
    AxisName,
    NonNegFloat,
    PositiveFloat,
    StrictModel,
)
from costream_compiler.validation import diagnostics_from_validation_error
from costream_compiler.yaml_loader import load_yaml_file

PROFILES_DIR = data_dir("profiles")
PLATFORMS_DIR = PROFILES_DIR / "platforms"

Level = Literal["low", "medium", "high"]


class ControllerProfile(StrictModel):
    description: str
    mode: Literal["impedance", "admittance"]
    compliant_axes: list[AxisName]
    stiffness: dict[AxisName, Level]
    force_target: dict[AxisName, Level] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _all_axes(self) -> "ControllerProfile":
        missing = {"x", "y", "z", "rx", "ry", "rz"} - set(self.stiffness)
        if missing:
            raise ValueError(
                f"stiffness must give a level for every axis; missing {sorted(missing)}"
            )
        return self


class GuardProfile(StrictModel):
    description: str
    force_limit: Literal["low", "medium", "high", "medium_band"]
    torque_limit: Literal["low", "medium_low", "medium"]
    no_progress_timeout: Literal["short", "medium", "long", "disabled"]
    retries: Literal["few", "some", "many"]


Vec7 = Annotated[list[float], Field(min_length=7, max_length=7)]


class Hardware(StrictModel):
    control_rate_hz: PositiveFloat
    joint_torque_limit_nm: Vec7
    joint_torque_rate_limit_nmps: PositiveFloat
    joint_velocity_limit_radps: Vec7
    joint_position_min_rad: Vec7
    joint_position_max_rad: Vec7
    cartesian_velocity_limit_mps: PositiveFloat
    cartesian_acceleration_limit_mps2: PositiveFloat
    cartesian_angular_velocity_limit_radps: PositiveFloat
    cartesian_angular_acceleration_limit_radps2: PositiveFloat
    gripper_max_width_m: PositiveFloat
    gripper_continuous_force_n: PositiveFloat
    #: the heaviest part the arm may carry (with the hand), kg (feasibility_platform.py)
    payload_kg: PositiveFloat | None = None
    dh_a_m: Vec7
    dh_d_m: Vec7
    dh_alpha_rad: Vec7
    flange_d_m: float
    hand_yaw_rad: float
    tcp_offset_m: float


class TransRot(StrictModel):
    translation_m: NonNegFloat
    rotation_rad: NonNegFloat


class SpeedSpec(StrictModel):
    v_mps: PositiveFloat
    a_mps2: PositiveFloat
    w_radps: PositiveFloat
    alpha_radps2: PositiveFloat


class Calibration(StrictModel):
    """Numbers for one platform. Field names carry their units."""

    platform: str
    version: int
    safety_margin: Annotated[float, Field(gt=0, le=1)]
    #: `verify` and `run` refuse a plan for this platform without a valid signature
    #: (costream_compiler/plan_policy.py)
    require_signature: bool = False
    hardware: Hardware
    stiffness: dict[Literal["translation_npm", "rotation_nmprad"], dict[Level, PositiveFloat]]
    damping_ratio: PositiveFloat
    effective_inertia: dict[Literal["translation_kg", "rotation_kgm2"], PositiveFloat]
    nullspace_stiffness_nmprad: NonNegFloat
    error_clip: TransRot
    admittance: dict[str, dict[str, PositiveFloat]]
    force_target_n: dict[Level, PositiveFloat]
    force_limit_n: dict[str, PositiveFloat]
    torque_limit_nm: dict[str, PositiveFloat]
    no_progress_timeout_s: dict[str, PositiveFloat | None]
    no_progress_min_advance_m: PositiveFloat
    retries: dict[str, Annotated[int, Field(ge=0, le=10)]]
    back_off_m: PositiveFloat
    #: attempts of a ``search_retry`` (points of its lateral search after the first try)
    search_points: Annotated[int, Field(ge=1, le=10)]
    contact_force_threshold_n: PositiveFloat
    #: integral action on the impedance's pose error (see the platform file)
    tracking_integral: dict[Literal["rate_per_s", "max_force_n", "max_torque_nm"], NonNegFloat]
    #: per force-limit level: the fastest a guarded descent meets its contact (the arm's
    #: momentum then stops in one contact; see the platform file); absent: 0.03 m/s
    contact_speed_mps: dict[str, PositiveFloat] | None = None
    success_tolerance: dict[
        Literal[
            "depth_m",
            "depth_free_running_m",
            "motion_pose_error_m",
            "motion_settle_s",
            "released_width_fraction",
            "force_fraction",
        ],
        PositiveFloat,
    ]
    slip_threshold: TransRot
    joint_limit_margin_rad: NonNegFloat
    stage_timeout: dict[Literal["factor", "extra_s"], PositiveFloat]
    residual_bounds: dict[str, TransRot]
    residual_limit: TransRot
    staleness_s: dict[Literal["anchor", "motion", "residual"], PositiveFloat]
    residual_rate: dict[Literal["translation_mps", "rotation_radps"], PositiveFloat]
    speed: dict[Literal["slow", "medium", "fast"], SpeedSpec]
    dwell_s: dict[Literal["short", "medium", "long"], PositiveFloat]
    overshoot_m: NonNegFloat
    insertion_overtravel_m: NonNegFloat = 0.0
    search: dict[str, PositiveFloat]
    gripper: dict[str, PositiveFloat]
    home_q: Vec7
    motion_resolution: dict[str, PositiveFloat]

    @model_validator(mode="after")
    def _within_hardware(self) -> "Calibration":
        m, hw = self.safety_margin, self.hardware
        problems = []
        for lvl, s in self.speed.items():
            if s.v_mps > m * hw.cartesian_velocity_limit_mps:
                problems.append(
                    f"speed.{lvl}.v_mps {s.v_mps} > {m} x {hw.cartesian_velocity_limit_mps}"
                )
            if s.a_mps2 > m * hw.cartesian_acceleration_limit_mps2:
                problems.append(f"speed.{lvl}.a_mps2 exceeds the margin-scaled limit")
            if s.w_radps > m * hw.cartesian_angular_velocity_limit_radps:
                problems.append(f"speed.{lvl}.w_radps exceeds the margin-scaled limit")
            if s.alpha_radps2 > m * hw.cartesian_angular_acceleration_limit_radps2:
                problems.append(f"speed.{lvl}.alpha_radps2 exceeds the margin-scaled limit")
        if self.gripper["grasp_force_n"] > hw.gripper_continuous_force_n:
            problems.append("gripper.grasp_force_n exceeds the hand's continuous force")
        for lvl, b in self.residual_bounds.items():
            if (
                b.translation_m > self.residual_limit.translation_m
                or b.rotation_rad > self.residual_limit.rotation_rad
            ):
                problems.append(f"residual_bounds.{lvl} exceeds residual_limit")
        if problems:
            raise ValueError("calibration outside its safety margin: " + "; ".join(problems))
        return self


def _load_model(path: Path, model: type, display: str):  # type: ignore[no-untyped-def]
    from costream_compiler.errors import InputError

    loaded = load_yaml_file(path, display)
    try:
        return model.model_validate(loaded.data)
    except ValidationError as e:
        raise InputError(diagnostics_from_validation_error(e, loaded)) from None


def _library(path: Path, model: type) -> dict:  # type: ignore[type-arg]
    from pydantic import RootModel

    root = RootModel[dict[str, model]]  # type: ignore[valid-type]
    return _load_model(path, root, _display(path)).root


def _display(path: Path) -> str:
    """``profiles/<file>`` for the library's own files, wherever the package is installed."""
    try:
        return (Path("profiles") / path.relative_to(PROFILES_DIR)).as_posix()
    except ValueError:
        return str(path)


@lru_cache(maxsize=4)
def controller_profiles() -> dict[str, ControllerProfile]:
    return _library(PROFILES_DIR / "controller_profiles.yaml", ControllerProfile)


@lru_cache(maxsize=4)
def guard_profiles() -> dict[str, GuardProfile]:
    return _library(PROFILES_DIR / "guard_profiles.yaml", GuardProfile)


def available_platforms() -> list[str]:
    return sorted(p.stem for p in PLATFORMS_DIR.glob("*.yaml"))


def calibration_path(platform: str) -> Path:
    from costream_compiler.errors import Diagnostic, InputError

    path = PLATFORMS_DIR / f"{platform}.yaml"
    if not path.is_file():
        raise InputError(
            Diagnostic(
                f"no calibration for platform '{platform}'",
                choices=available_platforms(),
                given=platform,
            )
        )
    return path


@lru_cache(maxsize=8)
def load_calibration(platform: str) -> Calibration:
    return _load_model(
        calibration_path(platform), Calibration, _display(calibration_path(platform))
    )


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def profile_source_files(platform: str) -> dict[str, Path]:
    """The profile inputs of a compile, by the name recorded in a plan."""
    return {
        "profiles/controller_profiles.yaml": PROFILES_DIR / "controller_profiles.yaml",
        "profiles/guard_profiles.yaml": PROFILES_DIR / "guard_profiles.yaml",
        f"profiles/platforms/{platform}.yaml": calibration_path(platform),
    }


def calibration_sha256(platform: str) -> str:
    """Hash of everything that maps profile IDs to numbers for ``platform``."""
    h = hashlib.sha256()
    for name, path in sorted(profile_source_files(platform).items()):
        h.update(name.encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()
