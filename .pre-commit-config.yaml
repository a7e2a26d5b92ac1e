# pre-commit install   (then ruff checks every commit; `pre-commit run --all-files` for the tree)
# The ruff version is pinned here and in the `test` extra of pyproject.toml: keep them equal.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff
  - repo: https://github.com/pre-commit/pre-commit-hooks
    rev: v5.0.0
    hooks:
      - id: check-yaml
      - id: check-toml
      - id: check-added-large-files
        args: [--maxkb=2000]
