"""docs/PARAMETERS.md is what the nodes declare: written from their specs, never by hand."""

from __future__ import annotations

from pathlib import Path

from moransac_ros.tools.param_docs import parameter_page

ROOT = Path(__file__).resolve().parents[1]


def test_the_parameter_page_is_up_to_date() -> None:
    page = (ROOT / 'docs' / 'PARAMETERS.md').read_text()
    assert page == parameter_page(), (
        'docs/PARAMETERS.md is stale: python -m moransac_ros.tools.param_docs > '
        'docs/PARAMETERS.md')


def test_the_page_shows_the_dataclass_limits() -> None:
    page = parameter_page()
    assert '| `pipeline.num_points` | `32768` | [64, 1000000] |' in page
    assert '| `merge.min_plane_fraction` | `0.8` | A number in (0.0, 1.0) |' in page
    assert "| `target.strategy` | `'highest_centroid'` | One of: highest_centroid, seal_aware |" \
        in page
