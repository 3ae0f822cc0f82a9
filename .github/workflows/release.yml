# Release: abi3 wheels (one per platform, CPython >= 3.11) and an sdist, each wheel installed and
# smoke-tested on its own platform (.ci/smoke_wheel.py: import, a tiny built-in scene), then
# published to PyPI on a version tag. Run by hand (workflow_dispatch) to build without publishing.
name: release

on:
  push:
    tags: ["v*"]
  workflow_dispatch:

permissions:
  contents: read

jobs:
  wheels:
    name: wheel ${{ matrix.os }} ${{ matrix.target }}
    runs-on: ${{ matrix.runner }}
    strategy:
      fail-fast: false
      matrix:
        include:
          # Linux wheels are built in the manylinux2014 containers (glibc 2.17), on native runners
          # so that each wheel is smoke-tested on the architecture it was built for.
          - { os: linux, target: x86_64, runner: ubuntu-24.04, manylinux: "2014" }
          - { os: linux, target: aarch64, runner: ubuntu-24.04-arm, manylinux: "2014" }
          - { os: macos, target: aarch64, runner: macos-14 }
          - { os: macos, target: x86_64, runner: macos-13 }
          - { os: windows, target: x64, runner: windows-latest }
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Build the wheel
        uses: PyO3/maturin-action@v1
        with:
          target: ${{ matrix.target }}
          manylinux: ${{ matrix.manylinux || 'auto' }}
          # baseline instruction set (no target-cpu): the closure picks its AVX2 path at run time
          args: --release --out dist
      - name: Smoke test (installed wheel, no source tree on the path)
        shell: bash
        run: |
          python -m venv smoke
          py="$PWD/smoke/bin/python"
          if [ -x "$PWD/smoke/Scripts/python" ]; then py="$PWD/smoke/Scripts/python"; fi
          "$py" -m pip install --upgrade pip
          "$py" -m pip install dist/*.whl
          cd "$RUNNER_TEMP"
          "$py" "$GITHUB_WORKSPACE/.ci/smoke_wheel.py"
      - uses: actions/upload-artifact@v4
        with:
          name: wheel-${{ matrix.os }}-${{ matrix.target }}
          path: dist

  sdist:
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - name: Build the sdist
        uses: PyO3/maturin-action@v1
        with:
          command: sdist
          args: --out dist
      - uses: actions/upload-artifact@v4
        with:
          name: sdist
          path: dist

  publish:
    # PyPI trusted publishing: the project's PyPI settings name this repository and workflow
    if: startsWith(github.ref, 'refs/tags/v')
    needs: [wheels, sdist]
    runs-on: ubuntu-24.04
    environment: pypi
    permissions:
      id-token: write
    steps:
      - uses: actions/download-artifact@v4
        with:
          path: dist
          merge-multiple: true
      - uses: pypa/gh-action-pypi-publish@release/v1
        with:
          packages-dir: dist
