"""
Training of the DPC network, in the paper's regime or in exactly the regime of inference.

The labels are the paper's RANSAC pseudo-labels (Sec. III-B, IV-A), or segment labels from a
network-free teacher or a synthetic frame's ground truth; the regime is the paper's or exactly
the regime inference runs the network in.

* :mod:`~moransac_core.training.config`: :class:`TrainConfig` and its groups, read from
  ``config/train/*.yaml`` by :func:`load_train_config`; the seed ranges kept apart for
  training (>= 1000), validation (900..999), evaluation (1) and tests.
* :mod:`~moransac_core.training.losses`: the contrastive L1 loss with per-cluster RANSAC
  inliers and outliers, :func:`contrastive_loss`, and its loop twin; inliers by segment and
  eq. 1 within parts (:func:`pseudo_labels`).
* :mod:`~moransac_core.training.labels`: the ``teacher`` and ``ground_truth`` label images,
  the teacher's per-frame cache.
* :mod:`~moransac_core.training.data`: the sample stream (synthetic clutter, frame folders,
  OCID/OSD, unlabeled lab frames), the ``paper`` and ``inference`` sample regimes,
  augmentation, batching, the DataLoader.
* :mod:`~moransac_core.training.validation`: loss and raw-cluster VOI/RI/SC on held-out
  synthetic frames.
* :mod:`~moransac_core.training.trainer`: :func:`train` (checkpoints, resume, CSV log, tqdm,
  DistributedDataParallel under torchrun) and :func:`profile_steps`.
"""

from moransac_core.training.config import (
    TRAIN_SEED_MIN,
    VALIDATION_SEED_RANGE,
    AugmentConfig,
    DataConfig,
    LossConfig,
    OptimConfig,
    SourceConfig,
    TrainConfig,
    ValidationConfig,
    load_train_config,
    save_train_config,
)
from moransac_core.training.errors import TrainingError
from moransac_core.training.losses import (
    LossOutput,
    PseudoLabels,
    contrastive_loss,
    contrastive_loss_from_labels,
    contrastive_loss_from_labels_naive,
    contrastive_loss_naive,
    draw_seeds,
    pseudo_labels,
    pseudo_labels_naive,
    ransac_pseudo_labels,
    ransac_pseudo_labels_naive,
)
from moransac_core.training.trainer import (
    COLUMNS,
    Trainer,
    learning_rate,
    profile_steps,
    read_log,
    train,
    training_step,
)

__all__ = [
    'COLUMNS',
    'TRAIN_SEED_MIN',
    'VALIDATION_SEED_RANGE',
    'AugmentConfig',
    'DataConfig',
    'LossConfig',
    'LossOutput',
    'OptimConfig',
    'PseudoLabels',
    'SourceConfig',
    'TrainConfig',
    'Trainer',
    'TrainingError',
    'ValidationConfig',
    'contrastive_loss',
    'contrastive_loss_from_labels',
    'contrastive_loss_from_labels_naive',
    'contrastive_loss_naive',
    'draw_seeds',
    'learning_rate',
    'load_train_config',
    'profile_steps',
    'pseudo_labels',
    'pseudo_labels_naive',
    'ransac_pseudo_labels',
    'ransac_pseudo_labels_naive',
    'read_log',
    'save_train_config',
    'train',
    'training_step',
]
