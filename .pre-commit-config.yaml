# Local hooks on the project's virtual environment (python3 -m venv .venv && .venv/bin/pip install -e '.[test]'):
# the same ruff and mypy as .ci/run, nothing fetched. Install with `pre-commit install`.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types_or: [python, pyi]
