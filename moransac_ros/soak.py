"""Run ``python -m moransac_ros.soak``, the first name of its tool in tools/."""

__all__: list[str] = []

if __name__ == '__main__':
    from moransac_ros.tools import run_tool

    run_tool('soak')
