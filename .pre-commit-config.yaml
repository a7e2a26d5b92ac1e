# pre-commit install   (then ruff checks every commit; `pre-commit run --all-files` for the tree)
# The ruff and mypy versions are pinned here and in the `test` extra of pyproject.toml: keep
# them equal (tests/test_project.py checks). mypy runs by hand until src/ is clean:
# `pre-commit run --hook-stage manual mypy --all-files` (or `mypy`, configured in pyproject.toml).
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff
  - repo: https://github.com/pre-commit/mirrors-mypy
    rev: v2.4.1
    hooks:
      - id: mypy
        stages: [manual]
        files: ^src/
        additional_dependencies: [numpy>=2]
  - repo: https://github.com/pre-commit/pre-commit-hooks
    rev: v5.0.0
    hooks:
      - id: check-yaml
      - id: check-toml
      - id: check-added-large-files
        args: [--maxkb=2000]
