# pre-commit install   (then ruff, ruff format and mypy check every commit; `pre-commit run --all-files` for the tree)
# The ruff and mypy versions are pinned here and in the `test` extra of pyproject.toml: keep
# them equal (tests/test_project.py checks). mypy checks the whole package on every commit that
# touches src/, as `mypy` (configured in pyproject.toml) does in .ci/run; its environment holds
# the typed libraries whose types it reads (numpy, numba, matplotlib).
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff
      - id: ruff-format
  - repo: https://github.com/pre-commit/mirrors-mypy
    rev: v2.4.1
    hooks:
      - id: mypy
        files: ^src/
        pass_filenames: false
        additional_dependencies: [numpy>=2, numba>=0.58, matplotlib>=3.6]
  - repo: https://github.com/pre-commit/pre-commit-hooks
    rev: v5.0.0
    hooks:
      - id: check-yaml
      - id: check-toml
      - id: check-added-large-files
        args: [--maxkb=2000]
