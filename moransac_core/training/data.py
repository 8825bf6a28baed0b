"""
Training clouds for DPC: frames from the sources, sampled, augmented, in network units.

The stream is random access by a global sample number ``s = 0, 1, 2, ...``, so a run can be
resumed at any step and split across processes without coordination: step t of rank r (of W)
takes samples ``(t * W + r) * B .. + B - 1`` (:class:`StepBatches`). Sample s belongs to epoch
``e = s // E`` (E = the sources' epoch shares together) at position ``s % E`` of a permutation
drawn from ``default_rng([seed, e])``; that position names a source and an item of it:

* a ``synthetic`` source's item i of epoch e is its frame ``g = e * share + i`` overall, i.e.
  ``generate_frame(seed_start + g // frames_per_seed, g % frames_per_seed)``: unlimited and
  never repeated, from training seeds >= 1000 only (see :mod:`.config`);
* a ``frames`` source's item i is its frame ``i % count`` (``repeat`` copies per epoch). Folders
  of ``.npz`` frames are read in place; other layouts (PNG pairs such as ``data/lab_tabletop``,
  OCID, OSD) are converted once into an ``.npz`` cache (:func:`resolve_sources`). No labels are
  needed: the loss makes its own.

Everything random about sample s (pixel sampling, augmentation, K and the FPS start) comes from
``default_rng([seed, s, 1])``; the loss's RANSAC uses ``default_rng([seed, s, 2])``
(:func:`loss_generator`). Each sample runs in the loader worker, outside autograd:
``rgbd_to_cloud`` (uniform pixel sample, Open3D normals), padding to ``num_points``, the
augmentations of :class:`~moransac_core.training.config.AugmentConfig`, network units and the
neighbour hierarchy (:func:`~moransac_core.model.network.prepare_input`), and the K seeds
(:func:`~moransac_core.training.losses.draw_seeds`).

The ``inference`` regime (``DataConfig.regime``, :func:`prepare_inference_sample`) makes the
sample as inference sees it instead: a cloud of ``cloud_points`` points (normals on it, as
``prepare_cloud``), augmented, split into ``num_parts`` parts by the inference's own
``split_parts``, then ``num_points`` points of it sampled for the network (the cloud-scope
pass with ``max_network_points``), ``seeds_per_part`` FPS seeds per part among them and the
part of every sampled point, so that the loss clusters within parts. With the ``teacher`` or
``ground_truth`` label source each point also carries its segment label (:mod:`.labels`).
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from moransac_core.errors import FrameError
from moransac_core.geometry.cloud import Cloud, rgbd_to_cloud, sample_cloud, valid_depth_mask
from moransac_core.io.frames import Frame
from moransac_core.model.config import DPCConfig
from moransac_core.model.network import prepare_input
from moransac_core.model.ops import Hierarchy, farthest_point_sample
from moransac_core.training.config import AugmentConfig, DataConfig, SourceConfig, TrainConfig
from moransac_core.training.errors import TrainingError
from moransac_core.training.labels import SegmentLabeller, point_segments
from moransac_core.training.losses import draw_seeds

__all__ = [
    'CACHE_VERSION',
    'Batch',
    'InferenceLayout',
    'ResolvedSource',
    'Sample',
    'StepBatches',
    'TrainingSamples',
    'augment_cloud',
    'collate_samples',
    'epoch_size',
    'inference_layout',
    'loss_generator',
    'make_loader',
    'part_seeds',
    'prepare_inference_sample',
    'prepare_sample',
    'resolve_sources',
    'sample_generator',
    'steps_for_epochs',
]

logger = logging.getLogger(__name__)

CACHE_VERSION = 1
"""Layout version of the frame cache; a cache of another version is rebuilt."""

_MAX_REPLACEMENTS = 16
"""Frames tried after one with too few valid pixels before a sample gives up."""


def sample_generator(seed: int, sample: int) -> np.random.Generator:
    """Return the generator of sample ``sample``'s pixels, augmentation and seeds."""
    return np.random.default_rng([int(seed), int(sample), 1])


def loss_generator(seed: int, sample: int) -> np.random.Generator:
    """Return the generator of sample ``sample``'s RANSAC pseudo-labels."""
    return np.random.default_rng([int(seed), int(sample), 2])


# --- sources ------------------------------------------------------------------------------


@dataclass(frozen=True)
class ResolvedSource:
    """
    A source ready for random access (picklable, for loader workers).

    Attributes
    ----------
    kind : ``'synthetic'`` or ``'frames'``.
    share : Items of this source per epoch.
    paths : ``frames``: the ``.npz`` frame files, in reader order, held-out ones removed.
    seed_start, frames_per_seed : ``synthetic``: the series numbering.
    synthetic : ``synthetic``: the ``SyntheticConfig``.
    label : For messages.

    """

    kind: str
    share: int
    paths: tuple[str, ...] = ()
    seed_start: int = 0
    frames_per_seed: int = 1
    synthetic: Any = None
    label: str = ''

    def frame(self, epoch: int, item: int) -> tuple[str, Frame]:
        """Return the name and frame of item ``item`` of epoch ``epoch``."""
        if self.kind == 'synthetic':
            from moransac_core.synthetic import frame_name, generate_frame

            overall = epoch * self.share + item
            seed = self.seed_start + overall // self.frames_per_seed
            index = overall % self.frames_per_seed
            return frame_name(seed, index), generate_frame(seed, index, self.synthetic)
        from moransac_core.io.frames import load_frame

        path = self.paths[item % len(self.paths)]
        return Path(path).stem, load_frame(path)

    def key(self, epoch: int, item: int) -> str:
        """Return a string that identifies the frame of :meth:`frame` (for the teacher's cache)."""
        if self.kind == 'synthetic':
            from moransac_core.synthetic import frame_name

            overall = epoch * self.share + item
            name = frame_name(self.seed_start + overall // self.frames_per_seed,
                              overall % self.frames_per_seed)
            return f'synthetic|{name}|{self.synthetic!r}'
        return f'file|{Path(self.paths[item % len(self.paths)]).resolve()}'


def _natural_key(path: Path) -> list[int | str]:
    return [int(part) if part.isdigit() else part for part in re.split(r'(\d+)', path.name)]


def _slug(text: str) -> str:
    return re.sub(r'[^A-Za-z0-9]+', '_', text).strip('_')[-60:] or 'frames'


def _kept(count: int, holdout_every: int) -> list[int]:
    """Positions kept for training: all, or all but every ``holdout_every``-th (1-based)."""
    if holdout_every == 0:
        return list(range(count))
    return [i for i in range(count) if (i + 1) % holdout_every != 0]


def _cache_frames(source: SourceConfig, root: Path, cache_dir: Path) -> list[str]:
    """Convert a non-npz folder into ``.npz`` frames once; return the kept frames' paths."""
    from moransac_core.io.datasets import iter_frames
    from moransac_core.io.frames import save_frame

    folder = cache_dir / _slug(str(root))
    manifest_path = folder / 'manifest.json'
    wanted = {'version': CACHE_VERSION, 'source': str(root)}
    if manifest_path.is_file():
        manifest = json.loads(manifest_path.read_text())
        if {key: manifest.get(key) for key in wanted} == wanted:
            files = [str(folder / name) for name in manifest['files']]
            if all(Path(f).is_file() for f in files):
                return [files[i] for i in _kept(len(files), source.holdout_every)]
    folder.mkdir(parents=True, exist_ok=True)
    files, failed = [], 0
    for position, (name, frame) in enumerate(iter_frames(root)):
        if isinstance(frame, FrameError):
            failed += 1
            logger.warning('training data: skipping %s (%s)', name, frame)
            continue
        file_name = f'{position:06d}_{_slug(name)}.npz'
        save_frame(folder / file_name, Frame(frame.rgb, frame.depth_m, frame.K, name=name))
        files.append(file_name)
    if failed:
        logger.warning('training data: %d of %d frames of %s could not be read', failed,
                       failed + len(files), root)
    manifest_path.write_text(json.dumps({**wanted, 'files': files}, indent=1))
    paths = [str(folder / name) for name in files]
    return [paths[i] for i in _kept(len(paths), source.holdout_every)]


def resolve_sources(config: DataConfig, cache_dir: str | Path | None,
                    build_cache: bool = True) -> tuple[ResolvedSource, ...]:
    """
    Turn the configured sources into :class:`ResolvedSource` objects.

    A ``frames`` folder of ``.npz`` files (or one file) is used in place, sorted by name in
    natural order; other layouts are read once with ``iter_frames`` and written to
    ``cache_dir`` (reused while its manifest names the same folder). With ``build_cache``
    false an existing cache is required (ranks other than 0 wait for rank 0 to build it).
    Raises :class:`~moransac_core.training.errors.TrainingError` for a missing path or a
    source without frames.
    """
    from moransac_core.io.datasets import detect_layout

    resolved = []
    for index, source in enumerate(config.sources):
        label = f'data.sources[{index}]'
        if source.kind == 'synthetic':
            resolved.append(ResolvedSource(
                'synthetic', source.frames_per_epoch, seed_start=source.seed_start,
                frames_per_seed=source.frames_per_seed, synthetic=source.synthetic_config(),
                label=f'{label} (synthetic seeds from {source.seed_start})'))
            continue
        root = Path(cast(str, source.path)).expanduser().resolve()
        try:
            layout = detect_layout(root)
        except FrameError as error:
            raise TrainingError(f'{label}: {error}') from error
        if layout in ('npz', 'npz_dir'):
            files = [root] if layout == 'npz' else sorted(root.glob('*.npz'), key=_natural_key)
            paths = [str(files[i]) for i in _kept(len(files), source.holdout_every)]
        else:
            if cache_dir is None:
                raise TrainingError(f'{label}: {root} ({layout}) needs a cache folder')
            if not build_cache:
                paths = _cache_frames_existing(root, Path(cache_dir), source)
            else:
                paths = _cache_frames(source, root, Path(cache_dir))
        if not paths:
            raise TrainingError(f'{label}: no usable frames in {root}')
        resolved.append(ResolvedSource('frames', len(paths) * source.repeat, paths=tuple(paths),
                                       label=f'{label} ({root}, {len(paths)} frames)'))
    return tuple(resolved)


def _cache_frames_existing(root: Path, cache_dir: Path, source: SourceConfig) -> list[str]:
    folder = cache_dir / _slug(str(root))
    try:
        manifest = json.loads((folder / 'manifest.json').read_text())
    except (OSError, ValueError) as error:
        raise TrainingError(f'the frame cache of {root} in {folder} is missing') from error
    files = [str(folder / name) for name in manifest['files']]
    return [files[i] for i in _kept(len(files), source.holdout_every)]


# --- augmentation -------------------------------------------------------------------------


def augment_cloud(cloud: Cloud, config: AugmentConfig, rng: np.random.Generator) -> Cloud:
    """
    Apply the augmentations of ``config`` to a camera-frame cloud (see ``AugmentConfig``).

    Roll and mirroring act on xyz and normals together; colour jitter on rgb. The draws are
    made in a fixed order whether or not an augmentation is enabled, so switching one off
    does not change the others.
    """
    angle = np.deg2rad(rng.uniform(-1.0, 1.0) * config.roll_deg_max)
    mirror = rng.random() < config.mirror_probability
    gains = 1.0 + rng.uniform(-1.0, 1.0, 3) * config.colour_gain_jitter
    offset = rng.uniform(-1.0, 1.0) * config.brightness_jitter
    cos, sin = np.cos(angle), np.sin(angle)
    rotation = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
    if mirror:
        rotation = np.diag([-1.0, 1.0, 1.0]) @ rotation
    xyz = (cloud.xyz.astype(np.float64) @ rotation.T).astype(np.float32)
    normals = (cloud.normals.astype(np.float64) @ rotation.T).astype(np.float32)
    noise = rng.normal(0.0, 1.0, cloud.rgb.shape) * config.colour_noise_std
    rgb = cloud.rgb * gains.astype(np.float32) + np.float32(offset) + noise.astype(np.float32)
    rgb = np.clip(rgb, 0.0, 1.0).astype(np.float32)
    return Cloud(xyz, rgb, normals, cloud.pixel_index, cloud.image_shape)


# --- samples and batches ------------------------------------------------------------------


@dataclass(frozen=True)
class Sample:
    """
    One prepared training cloud.

    Attributes
    ----------
    features : (1, N, C) float32: xyz in network units, then rgb and normal (or normal).
    hierarchy : Its neighbour hierarchy (batch size 1).
    length : Valid points; rows ``length..N-1`` are padding (repeats of valid points).
    seeds : (K,) int64 FPS seeds among the valid points.
    sample : The global sample number.
    name : Name of the source frame.
    cloud : The camera-frame cloud (metres) behind ``features``, if asked for.
    parts : ``inference`` regime: (length,) int64 K-means part of every valid point.
    seed_parts : ``inference`` regime: (K,) int64 part of every seed.
    segments : ``teacher``/``ground_truth`` labels: (length,) int64 segment of every valid
        point (<= 0: none).

    """

    features: torch.Tensor
    hierarchy: Hierarchy
    length: int
    seeds: np.ndarray
    sample: int
    name: str
    cloud: Cloud | None = None
    parts: np.ndarray | None = None
    seed_parts: np.ndarray | None = None
    segments: np.ndarray | None = None


@dataclass(frozen=True)
class Batch:
    """
    Samples stacked for one step.

    Attributes
    ----------
    features : (B, N, C) float32 network input.
    hierarchy : The stacked hierarchy (batch size B).
    lengths : (B,) int64 valid points per cloud.
    seeds : Per cloud, (K_b,) int64 seed indices.
    samples : Global sample numbers (they seed the loss's RANSAC).
    names : Source frame names.
    parts, seed_parts, segments : Per cloud, those of :class:`Sample` (None entries when
        not used; empty tuples mean None for every cloud).

    """

    features: torch.Tensor
    hierarchy: Hierarchy
    lengths: torch.Tensor
    seeds: tuple[np.ndarray, ...]
    samples: tuple[int, ...]
    names: tuple[str, ...]
    parts: tuple[np.ndarray | None, ...] = ()
    seed_parts: tuple[np.ndarray | None, ...] = ()
    segments: tuple[np.ndarray | None, ...] = ()

    def to(self, device: torch.device | str) -> Batch:
        """Return the batch with its tensors on ``device``."""
        return Batch(self.features.to(device), self.hierarchy.to(device), self.lengths,
                     self.seeds, self.samples, self.names, self.parts, self.seed_parts,
                     self.segments)

    def extras(self, index: int) -> dict[str, np.ndarray | None]:
        """``parts``, ``seed_parts`` and ``segments`` of cloud ``index`` (None where unset)."""
        return {name: (values[index] if values else None) for name, values in (
            ('parts', self.parts), ('seed_parts', self.seed_parts),
            ('segments', self.segments))}


def collate_samples(samples: Sequence[Sample]) -> Batch:
    """Stack :class:`Sample` objects into a :class:`Batch` (the DataLoader's collate_fn)."""
    return Batch(
        torch.cat([s.features for s in samples]),
        Hierarchy.stack([s.hierarchy for s in samples]),
        torch.tensor([s.length for s in samples], dtype=torch.int64),
        tuple(s.seeds for s in samples),
        tuple(s.sample for s in samples),
        tuple(s.name for s in samples),
        tuple(s.parts for s in samples),
        tuple(s.seed_parts for s in samples),
        tuple(s.segments for s in samples),
    )


class _TooFewPointsError(TrainingError):
    """A frame has fewer valid pixels than ``DataConfig.min_valid_points``."""


def prepare_sample(frame: Frame, rng: np.random.Generator, data: DataConfig,
                   augment: AugmentConfig | None, k_range: tuple[int, int], model: DPCConfig,
                   sample: int = 0, name: str = '', keep_cloud: bool = False) -> Sample:
    """
    Turn one frame into a :class:`Sample` (cloud, padding, augmentation, units, hierarchy).

    ``augment=None`` skips augmentation (validation); ``keep_cloud`` keeps the padded,
    augmented camera-frame cloud in the sample. Raises a TrainingError when the
    frame has fewer than ``data.min_valid_points`` valid pixels.
    """
    cloud = rgbd_to_cloud(frame.rgb, frame.depth_m, frame.K, normals_knn=data.normals_knn,
                          num_points=data.num_points, rng=rng)
    if len(cloud) < max(data.min_valid_points, 3):
        raise _TooFewPointsError(f'{name}: {len(cloud)} valid pixels')
    length = min(len(cloud), data.num_points)
    cloud, _ = sample_cloud(cloud, data.num_points, rng, pad=True)
    if augment is not None:
        cloud = augment_cloud(cloud, augment, rng)
    features, hierarchy = prepare_input(cloud.features(model.use_rgb), model)
    xyz = features[0, :, :3].numpy()
    seeds = draw_seeds(xyz, length, k_range[0], k_range[1], rng)
    return Sample(features, hierarchy, length, seeds, int(sample), name,
                  cloud if keep_cloud else None)


@dataclass(frozen=True)
class InferenceLayout:
    """
    The inference-regime view of one frame, before the network input is built.

    Attributes
    ----------
    cloud : The (augmented) camera-frame cloud of up to ``cloud_points`` points, metres.
    part : (len(cloud),) int64 K-means part of every cloud point (``split_parts``).
    index : (num_points,) int64 cloud rows of the network sample (padded by repetition when
        the cloud is smaller); its first ``length`` rows are distinct.
    length : Valid rows of ``index``.

    """

    cloud: Cloud
    part: np.ndarray
    index: np.ndarray
    length: int


def inference_layout(frame: Frame, rng: np.random.Generator, data: DataConfig,
                     augment: AugmentConfig | None, model: DPCConfig,
                     name: str = '') -> InferenceLayout:
    """
    Cloud, K-means parts and network sample of ``frame`` as inference makes them.

    The cloud is ``rgbd_to_cloud`` with ``data.cloud_points`` and ``data.normals_knn`` (what
    ``prepare_cloud`` does, with the sample's own generator), augmented, then split by the
    inference's :func:`~moransac_core.inference.mo_ransac.split_parts` on its features; the
    network sample is ``data.num_points`` of its points, uniformly without replacement (as
    ``max_network_points``). Raises a TrainingError for too few valid pixels.
    """
    from moransac_core.inference.mo_ransac import split_parts

    cloud = rgbd_to_cloud(frame.rgb, frame.depth_m, frame.K, normals_knn=data.normals_knn,
                          num_points=data.cloud_points, rng=rng)
    if len(cloud) < max(data.min_valid_points, 3):
        raise _TooFewPointsError(f'{name}: {len(cloud)} valid pixels')
    if augment is not None:
        cloud = augment_cloud(cloud, augment, rng)
    part = split_parts(cloud.features(model.use_rgb), data.num_parts, data.kmeans_fit_points,
                       data.kmeans_n_init, int(rng.integers(2**31 - 1)), rng)
    _, index = sample_cloud(cloud, data.num_points, rng, pad=True)
    return InferenceLayout(cloud, part, index, min(len(cloud), data.num_points))


def part_seeds(xyz: np.ndarray, parts: np.ndarray, seeds_per_part: int,
               rng: np.random.Generator | None) -> tuple[np.ndarray, np.ndarray]:
    """
    ``seeds_per_part`` FPS seeds in every part (all points of a smaller part).

    ``xyz`` (n, 3) any unit, ``parts`` (n,) int. FPS starts at a random point of the part
    (``rng``), or at its first point with ``rng`` None (as inference does). Returns the (K,)
    int64 seed indices and the (K,) part of each, parts in increasing order.
    """
    seeds, seed_parts = [], []
    for part in np.unique(parts):
        members = np.flatnonzero(parts == part)
        k = min(seeds_per_part, len(members))
        start = 0 if rng is None else int(rng.integers(len(members)))
        seeds.append(members[farthest_point_sample(xyz[members], k, start)])
        seed_parts.append(np.full(k, part, np.int64))
    return np.concatenate(seeds).astype(np.int64), np.concatenate(seed_parts)


def prepare_inference_sample(frame: Frame, rng: np.random.Generator, data: DataConfig,
                             augment: AugmentConfig | None, model: DPCConfig, sample: int = 0,
                             name: str = '', label_image: np.ndarray | None = None,
                             keep_cloud: bool = False) -> Sample:
    """
    Prepare a :class:`Sample` in the ``inference`` regime.

    See the module docstring and :func:`inference_layout`.

    The features are the network sample's (centred on it, as inference's cloud-scope pass);
    ``parts`` and ``seeds`` (``data.seeds_per_part`` per part, FPS on the sampled points of
    each part) cover its first ``length`` points; ``segments`` come from ``label_image``
    (H, W) at the points' pixels when given. ``keep_cloud`` keeps the network sample's cloud.
    """
    layout = inference_layout(frame, rng, data, augment, model, name)
    sampled = layout.cloud.subset(layout.index)
    features, hierarchy = prepare_input(sampled.features(model.use_rgb), model)
    length = layout.length
    parts = layout.part[layout.index[:length]]
    xyz = features[0, :length, :3].numpy()
    seeds, seed_parts = part_seeds(xyz, parts, data.seeds_per_part, rng)
    segments = None
    if label_image is not None:
        segments = point_segments(label_image, sampled.pixel_index[:length])
    return Sample(features, hierarchy, length, seeds, int(sample), name,
                  sampled if keep_cloud else None, parts, seed_parts, segments)


class TrainingSamples(Dataset[Sample]):
    """
    Map-style dataset: index ``s`` is global sample ``s`` of the stream (module docstring).

    ``len()`` is the epoch size E; indices beyond it are valid (later epochs). With the
    ``teacher`` or ``ground_truth`` label source every sample carries its points' segments
    (:class:`~moransac_core.training.labels.SegmentLabeller`, teacher images cached in
    ``teacher_cache``; None: not cached).
    """

    def __init__(self, sources: Sequence[ResolvedSource], config: TrainConfig,
                 teacher_cache: str | Path | None = None) -> None:
        if not sources:
            raise TrainingError('no training sources')
        self.sources = tuple(sources)
        self.data = config.data
        self.augment = config.augment
        self.k_range = (config.loss.k_min, config.loss.k_max)
        self.model = config.model
        self.seed = config.seed
        self.bounds = np.cumsum([s.share for s in self.sources])
        self._permutation: tuple[int, np.ndarray] | None = None
        source = config.loss.label_source
        self.labeller = None if source == 'ransac' else SegmentLabeller(source, teacher_cache)

    def __len__(self) -> int:
        return int(self.bounds[-1])

    def locate(self, sample: int) -> tuple[int, int, int]:
        """Return ``(source index, item, epoch)`` of global sample ``sample``."""
        size = len(self)
        epoch, position = divmod(int(sample), size)
        if self._permutation is None or self._permutation[0] != epoch:
            order = np.random.default_rng([self.seed, epoch]).permutation(size)
            self._permutation = (epoch, order)
        slot = int(self._permutation[1][position])
        source = int(np.searchsorted(self.bounds, slot, side='right'))
        start = 0 if source == 0 else int(self.bounds[source - 1])
        return source, slot - start, epoch

    def __getitem__(self, sample: int) -> Sample:
        rng = sample_generator(self.seed, sample)
        for attempt in range(_MAX_REPLACEMENTS):
            source, item, epoch = self.locate(int(sample) + attempt)
            name, frame = self.sources[source].frame(epoch, item)
            try:
                return self._prepare(frame, rng, sample, name,
                                     cast('Callable[[], str]', lambda s=source, e=epoch, i=item:
                                          self.sources[s].key(e, i)))
            except _TooFewPointsError as reason:
                logger.warning('training data: %s; taking the next frame', reason)
        raise TrainingError(f'sample {sample}: {_MAX_REPLACEMENTS} frames in a row had fewer '
                            f'than {self.data.min_valid_points} valid pixels')


    def _prepare(self, frame: Frame, rng: np.random.Generator, sample: int, name: str,
                 key: Callable[[], str]) -> Sample:
        """
        One sample of ``frame`` in the configured regime.

        With segments if the label source needs them (``key()`` names the frame for the
        teacher's cache).
        """
        labels = None
        if self.labeller is not None:
            valid = int(np.count_nonzero(valid_depth_mask(frame.depth_m)))
            if valid < max(self.data.min_valid_points, 3):  # before the teacher's 0.7 s
                raise _TooFewPointsError(f'{name}: {valid} valid pixels')
            labels = self.labeller(frame, key(), name)
        if self.data.regime == 'inference':
            return prepare_inference_sample(frame, rng, self.data, self.augment, self.model,
                                            sample, name, labels)
        result = prepare_sample(frame, rng, self.data, self.augment, self.k_range, self.model,
                                sample, name, keep_cloud=labels is not None)
        if labels is None:
            return result
        from dataclasses import replace

        return replace(result, cloud=None,
                       segments=point_segments(labels, cast('Cloud', result.cloud)
                                               .pixel_index[:result.length]))


class StepBatches(Sampler[list[int]]):
    """
    Batches of global sample numbers for steps ``start_step .. total_steps - 1`` of one rank.

    Step t of rank r of W takes samples ``(t * W + r) * B .. (t * W + r) * B + B - 1``.
    """

    def __init__(self, batch_size: int, start_step: int, total_steps: int, rank: int = 0,
                 world_size: int = 1) -> None:
        self.batch_size = batch_size
        self.start_step = start_step
        self.total_steps = total_steps
        self.rank = rank
        self.world_size = world_size

    def __iter__(self) -> Iterator[list[int]]:
        for step in range(self.start_step, self.total_steps):
            base = (step * self.world_size + self.rank) * self.batch_size
            yield list(range(base, base + self.batch_size))

    def __len__(self) -> int:
        return max(self.total_steps - self.start_step, 0)


def _worker_init(_: int) -> None:
    torch.set_num_threads(1)


def make_loader(dataset: TrainingSamples, start_step: int, total_steps: int, rank: int = 0,
                world_size: int = 1) -> torch.utils.data.DataLoader[Sample]:
    """
    Make the DataLoader of one rank: :class:`StepBatches`, :func:`collate_samples`, workers.

    Workers are started with ``forkserver`` (not ``fork``): the training process has used
    OpenMP (torch, Open3D) by then, and a forked OpenMP runtime can hang.
    """
    data = dataset.data
    workers = data.num_workers
    options: dict[str, Any] = {}
    if workers > 0:
        options = {'multiprocessing_context': 'forkserver', 'worker_init_fn': _worker_init,
                   'prefetch_factor': data.prefetch_factor, 'persistent_workers': False}
    return torch.utils.data.DataLoader(
        dataset, batch_sampler=StepBatches(data.batch_size, start_step, total_steps, rank,
                                           world_size),
        collate_fn=collate_samples, num_workers=workers, **options)


def epoch_size(sources: Sequence[ResolvedSource]) -> int:
    """Count the samples per epoch: the sources' shares together."""
    return int(sum(s.share for s in sources))


def steps_for_epochs(epochs: float, sources: Sequence[ResolvedSource], batch_size: int,
                     world_size: int) -> int:
    """Count the steps that cover ``epochs`` epochs with ``batch_size * world_size`` a step."""
    return max(1, math.ceil(epochs * epoch_size(sources) / (batch_size * world_size)))
