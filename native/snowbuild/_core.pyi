"""Type stub of the compiled engine module (native/bindings/module.cc)."""

import enum
from typing import Optional

import numpy as np
import numpy.typing as npt

__version__: str

class Cancelled(RuntimeError):
    """A long call stopped because its Interrupter was canceled."""

class Interrupter:
    """Progress and cancel for long calls; cancel() may be called from any thread."""
    def __init__(self) -> None: ...
    def cancel(self) -> None: ...
    def reset(self) -> None: ...
    @property
    def canceled(self) -> bool: ...
    @property
    def percent(self) -> int: ...

class OpenMeshPolicy(enum.Enum):
    """What scan_convert does with a mesh that has holes or non-manifold edges."""
    SOLIDIFY = ...  # give it solidify_thickness voxels of thickness behind its faces (below a ground plane)
    CLOSE_SHELL = ...  # wrap it in a shell 2 * shell_offset voxels thick
    REFUSE = ...  # raise ValueError naming the mesh

class Mesh:
    """A validated world-space mesh (metres, Z up); raises ValueError naming it when malformed."""
    def __init__(
        self,
        name: str,
        vertices: npt.ArrayLike,
        triangles: Optional[npt.ArrayLike] = None,
        quads: Optional[npt.ArrayLike] = None,
        sticks: Optional[npt.ArrayLike] = None,  # per face, triangles then quads: False = snow does not stick
    ) -> None: ...
    @property
    def name(self) -> str: ...
    @property
    def non_sticking_faces(self) -> int: ...  # faces that block snow and wind but hold none
    @property
    def vertex_count(self) -> int: ...
    @property
    def triangle_count(self) -> int: ...
    @property
    def quad_count(self) -> int: ...
    @property
    def area(self) -> float: ...
    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]: ...
    def topology(self) -> dict[str, int | bool]: ...

class LevelSet:
    """A narrow-band signed distance field (OpenVDB FloatGrid, class level set)."""
    name: str
    @property
    def voxel_size(self) -> float: ...
    @property
    def half_width(self) -> float: ...
    @property
    def active_voxel_count(self) -> int: ...
    @property
    def memory_bytes(self) -> int: ...
    @property
    def is_empty(self) -> bool: ...
    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]: ...
    def sample(self, points: npt.ArrayLike) -> npt.NDArray[np.float32]: ...
    def volume(self) -> float: ...
    def area(self) -> float: ...
    def min_value(self) -> float: ...
    def to_mesh(
        self, isovalue: float = 0.0, adaptivity: float = 0.0
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]: ...
    def copy(self) -> "LevelSet": ...

class VoxelMask:
    """A set of voxels (OpenVDB BoolGrid): see no_stick_mask."""
    @property
    def name(self) -> str: ...
    @property
    def voxel_size(self) -> float: ...
    @property
    def active_voxel_count(self) -> int: ...

def no_stick_mask(meshes: list[Mesh], voxel_size: float,
                  interrupter: Optional[Interrupter] = None) -> Optional[VoxelMask]:
    """The voxels next to faces that hold no snow (Mesh sticks), for Simulation(no_stick=...): built from
    the same meshes at the solid's voxel size; None when snow may stick on every face. GIL released."""

class DualLevelSet:
    """The static solid phi_S and the dynamic snow surface phi_D; the snow layer is phi_D - phi_S."""
    def __init__(self, solid: LevelSet, surface: Optional[LevelSet] = None) -> None: ...
    @property
    def solid(self) -> LevelSet: ...
    @property
    def surface(self) -> LevelSet: ...
    def snow_layer(self) -> LevelSet: ...

def estimate_scan_bytes(meshes: list[Mesh], voxel_size: float, half_width: float = 3.0) -> int: ...
def scan_convert(
    meshes: list[Mesh],
    voxel_size: float,
    half_width: float = 3.0,
    open_meshes: OpenMeshPolicy = OpenMeshPolicy.SOLIDIFY,
    solidify_thickness: float = 3.0,
    shell_offset: float = 1.0,
    memory_budget: float = 8 * 2**30,
    interrupter: Optional[Interrupter] = None,
) -> LevelSet: ...
def write_vdb(path: str, grids: list[LevelSet], metadata: dict[str, bool | int | float | str] = ...) -> None: ...
def read_vdb(
    path: str, memory_budget: float = 8 * 2**30
) -> tuple[dict[str, LevelSet], dict[str, bool | int | float | str]]: ...
def read_vdb_metadata(path: str) -> dict[str, bool | int | float | str]: ...

# ---- snow buildup (native/engine/include/snow/Buildup*.h) ------------------------------------------

def angle_of_repose(temperature: float) -> float:
    """theta_AOR in degrees for a temperature in degrees C on [-35, 0]; ValueError outside."""

def shape_volume(radius: float, height: float, alpha: float = 0.8) -> float:
    """V_s = pi h r^2 C_alpha, the volume under the shape function F_s."""

def shape_height(radius: float, theta: float, theta_aor: float) -> float:
    """h_AOR = r tan(theta - theta_AOR) clamped to [0, r]; angles in degrees."""

class BuildupSettings:
    """Every setting of a buildup run; metres, seconds, degrees C; Z up, gravity -Z."""
    temperature: float  # degrees C on [-35, 0]
    radius: float  # package radius r (m)
    alpha: float  # shape smoothing in (0, 1]
    snowfall: float  # depth of snow per frame over the emitter patch (m)
    terminal_speed: float  # fall speed of a snowflake in still air (m/s)
    buffer_size: int  # deposits per batch before a (masked) re-initialization
    seed: int
    min_package_volume: float  # remainders below this are not traced (m^3); 0 = a quarter voxel
    max_steps: int  # steps a package may take before it counts as lost
    deposit_domain: str  # "hold" (default), "package_sphere" (the paper's literal rule) or "fit_volume" (see Buildup.h)
    wind_speed: float  # global wind (m/s); 0 = still air, no wind solve
    wind_direction: float  # azimuth the wind blows towards, degrees counter-clockwise from +X
    wind_resolution: int  # fluid cells along the wind domain's longest axis
    wind_padding: float  # wind-domain margin, as a fraction of the scene's longest side
    wind_tolerance: float  # steady state: max velocity change per iteration / wind speed
    wind_max_iterations: int  # advection-projection iterations of the first solve
    flutter: float  # amplitude of seeded random gusts on falling packages (m/s)
    def __init__(self) -> None: ...
    def validate(self) -> None:
        """Raise ValueError naming the first setting out of its range (settings_schema())."""
    def to_dict(self) -> dict[str, float | int | str]: ...

def settings_schema() -> list[dict]:
    """The engine's settings, in documentation order: name, kind ("float", "int", "choice"), default, min
    and max (inclusive; numbers only), unit, doc, cached, choices, range (as messages print it)."""

class Simulation:
    """The dual level set plus the buildup state between frames; one run_frame() call runs one frame."""
    def __init__(self, solid: LevelSet, settings: BuildupSettings, no_stick: Optional[VoxelMask] = None) -> None: ...
    @staticmethod
    def restore(solid: LevelSet, surface: LevelSet, settings: BuildupSettings, frame: int,
                emission_carry: float, wind_state: list[LevelSet] = ...,
                no_stick: Optional[VoxelMask] = None) -> "Simulation": ...
    @property
    def no_stick(self) -> Optional[VoxelMask]: ...  # not saved with a frame: rebuilt from the meshes
    def sticks_at(self, points: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """Whether snow landing at each world point may stay: False on the bare surface of a face that
        holds no snow."""
    def wind_state(self) -> list[LevelSet]:
        """Grids wind_x, wind_y, wind_z, wind_p, wind_solid to save with a frame (empty in still air)."""
    @property
    def frame(self) -> int: ...  # frames completed so far
    @property
    def emission_carry(self) -> float: ...  # fractional package carried to the next frame
    @property
    def settings(self) -> BuildupSettings: ...
    @property
    def solid(self) -> LevelSet: ...
    @property
    def surface(self) -> LevelSet: ...  # a snapshot copy of phi_D
    def snow_layer(self) -> LevelSet: ...
    def run_frame(self, interrupter: Optional[Interrupter] = None) -> dict[str, float | int]:
        """Emit, trace, deposit and re-initialize one frame; returns its statistics. GIL released.
        Raises Cancelled (state unchanged: the last complete frame stays intact)."""

def required_half_width(radius: float, voxel_size: float) -> float:
    """Narrow-band half width (voxels) a simulation needs: ceil(r / dx) + 2, clamped to [3, 10]. Past 10 voxels
    the collision test |phi| <= r reads a coarse collision field the simulation builds itself."""

def estimate_collision_bytes(meshes: list[Mesh], voxel_size: float, radius: float) -> int:
    """Peak bytes of that coarse collision field (0 where the band covers the collision test itself)."""

class WindField:
    """A Stable-Fluids wind field (staggered grid) around a scene; solid where phi_D < 0, and closed faces
    wherever a solid lies between two cell centres (a wall thinner than a cell still blocks the air)."""
    def __init__(self, solid: LevelSet, settings: BuildupSettings, surface: Optional[LevelSet] = None) -> None:
        """The field a Simulation of `solid` solves: its domain around phi_S, its solid cells those of
        `surface` (phi_D; the solid itself when not given)."""
    def solve(self, interrupter: Optional[Interrupter] = None) -> dict[str, float | int | bool]:
        """Solve to a steady state; GIL released; raises Cancelled soon after interrupter.cancel()."""
    def velocity(self, points: npt.ArrayLike) -> npt.NDArray[np.float64]: ...
    @property
    def cell_size(self) -> float: ...
    @property
    def dims(self) -> tuple[int, int, int]: ...
    @property
    def origin(self) -> tuple[float, float, float]: ...
    def max_divergence(self) -> float: ...
    def closed_faces(self, axis: int) -> "numpy.ndarray":
        """Booleans [i, j, k] over the faces normal to axis: True where no air passes."""

def set_thread_count(n: int) -> None:
    """Limit TBB to n threads for the following calls (0 = all cores)."""
