"""What several test modules share, in one place: importable as ``testkit`` because
pyproject.toml's pytest ``pythonpath`` puts ``tests/`` on ``sys.path``; no test module imports
another."""
