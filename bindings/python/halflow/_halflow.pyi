"""Types of the native module (re-exported by `halflow`); docstrings with examples are on the objects themselves."""

import os
from typing import Any, Literal, Optional, Sequence, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, os.PathLike[str]]
# (N, 3) or (N, >=3) float32/float64; columns 0-2 are x, y, z. C-contiguous (N, 3) float32 is read in place.
Points = Union[npt.NDArray[np.float32], npt.NDArray[np.float64]]
F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]

class Region:
    """Which points of a scan the network sees: `halflow flow`'s region options, same names and defaults."""

    def __init__(
        self,
        *,
        max_depth: float = 35.0,
        keep_behind: bool = False,
        ground_height: Union[float, Literal["auto"]] = -1.35,
        keep_ground: bool = False,
        max_radius: Optional[float] = None,
    ) -> None: ...
    @staticmethod
    def all() -> "Region":
        """Every point (the CLI's --no-region)."""
    @property
    def max_depth(self) -> float: ...
    @property
    def keep_behind(self) -> bool: ...
    @property
    def ground_height(self) -> Union[float, Literal["auto"]]: ...
    @property
    def keep_ground(self) -> bool: ...
    @property
    def max_radius(self) -> Optional[float]: ...
    @property
    def everything(self) -> bool: ...

class FlowResult:
    """The network's sampled PC1 points and their flow."""

    @property
    def points(self) -> F32:
        """(n0, 3) float32: the sampled PC1 points (input coordinates)."""
    @property
    def flow(self) -> F32:
        """(n0, 3) float32: their scene flow (metres, network frame)."""
    @property
    def rows(self) -> npt.NDArray[np.int64]:
        """(n0,) int64: the PC1 row of each point."""
    @property
    def center(self) -> F32:
        """(3,) float32: the centroid subtracted from both clouds."""
    @property
    def levels(self) -> list[tuple[F32, F32]]:
        """Levels 1-3 (1024, 256, 64 points) as (points, flow) with all_levels=True, else []."""

class Engine:
    """The network on one device; thread-safe (calls run one at a time)."""

    def __init__(self, weights: Optional[PathLike] = None, preset: str = "ft3d", adapter: Optional[str] = None) -> None: ...
    @property
    def device(self) -> str: ...
    @property
    def preset(self) -> str: ...
    @property
    def n(self) -> int:
        """Points the network samples per cloud."""
    @property
    def n0(self) -> int:
        """Layer-0 points: the points flow is predicted for."""
    def flow(self, pc1: Points, pc2: Points, *, seed: int = 0, as_given: bool = False, all_levels: bool = False) -> FlowResult:
        """Scene flow of pc1 towards pc2, both in the network frame (x left, y up, z forward)."""
    def scan_flow(
        self,
        pc1: Points,
        pc2: Points,
        *,
        frame: Literal["velodyne", "net"] = "velodyne",
        region: Optional[Region] = None,
        passes: int = 1,
        seed: int = 0,
        refine: bool = True,
    ) -> F32:
        """(N, 3) float32 flow for every pc1 row, in `frame` (as `halflow flow -o x.npy`): refined, finite for every
        finite row; with refine=False the network's alone, NaN outside the region."""
    def scan_flow_details(
        self,
        pc1: Points,
        pc2: Points,
        *,
        frame: Literal["velodyne", "net"] = "velodyne",
        region: Optional[Region] = None,
        passes: int = 1,
        seed: int = 0,
        refine: bool = True,
    ) -> dict[str, Any]:
        """scan_flow's "flow" with "labels" ((N,) uint8: 0 static, 1 moving, 2 unknown) and "summary" (the CLI's
        JSON sidecar: "ego_motion" 4x4, "objects", "labels", "notes"); both None with refine=False."""

class Odometry:
    """Poses from scene flow, one Velodyne-frame scan at a time, equal to `halflow odometry`'s."""

    def __init__(
        self,
        engine: Engine,
        *,
        solver: Literal["cauchy", "plain"] = "cauchy",
        region: Optional[Region] = None,
        calib: Union[PathLike, F64, None] = None,
        seed: int = 0,
        refine: bool = True,
    ) -> None: ...
    def push(self, scan: Points) -> F64:
        """Takes the next scan and returns its (3, 4) pose (the first is the identity)."""
    @property
    def poses(self) -> F64:
        """(K, 3, 4) float64: every pose so far (the lines of the CLI's pose file)."""
    @property
    def engine(self) -> Engine: ...
    def __len__(self) -> int: ...

@overload
def read_cloud(path: PathLike, *, intensity: Literal[False] = False) -> F32: ...
@overload
def read_cloud(path: PathLike, *, intensity: Literal[True]) -> tuple[F32, Optional[F32]]: ...
def convert(ckpt: PathLike, out: PathLike, *, meta: Optional[dict[str, str]] = None) -> None:
    """The authors' TensorFlow checkpoint (or TF-named safetensors) to the halflow weights format."""
def adapters() -> list[dict[str, str]]:
    """The adapters the engine can use (name, backend, device_type, driver), preferred first."""
def write_mcap(
    engine: Engine,
    source: Union[PathLike, Sequence[Points]],
    output: PathLike,
    *,
    topic: Optional[str] = None,
    pair: Optional[tuple[int, int]] = None,
    stamps: Optional[Sequence[float]] = None,
    frame_id: str = "velodyne",
    frame: Optional[Literal["velodyne", "net"]] = None,
    region: Optional[Region] = None,
    passes: int = 1,
    seed: int = 0,
    refine: bool = True,
    serve: Optional[str] = None,
) -> dict[str, Any]:
    """Every consecutive pair of a recording's topic, a folder of scans or arrays, for Foxglove (`halflow flow ... -o x.mcap`)."""
