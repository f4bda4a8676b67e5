# The same static checks CI runs (tests/test_static.py): ruff check, ruff format and mypy through the
# project's own configuration. Install once with `pip install pre-commit && pre-commit install`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: python -m ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: python -m ruff format --check
        language: system
        types: [python]
      - id: mypy
        name: mypy (tests/typecheck.py, the installed layout)
        entry: python tests/typecheck.py
        language: system
        types: [python]
        pass_filenames: false
