"""ssgd's Python tools: PyTorch reference modules, fixture writers, scene generation, training and benchmarks.

Run them from the repository root as modules, for example
`.venv/bin/python -m tools.scenes.gen_scenes --help`. The groups import only downward:
`ref` (reference modules) <- `fixtures`, `scenes` <- `train`, `bench`.
"""
