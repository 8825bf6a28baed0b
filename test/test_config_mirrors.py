"""The YAML files in config/ mirror the defaults of the core config dataclasses."""

from pathlib import Path

import yaml

from moransac_core.pipeline import PipelineConfig

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_segmenter_yaml_mirrors_pipeline_defaults() -> None:
    config = yaml.safe_load((CONFIG / 'segmenter.yaml').read_text())
    params = config['segmenter']['ros__parameters']
    defaults = PipelineConfig()
    assert params['pipeline'] == {
        'num_points': defaults.num_points, 'normals_knn': defaults.normals_knn,
        'seed': defaults.seed,
    }
    from moransac_core.methods import METHODS

    assert params['method'] in METHODS
