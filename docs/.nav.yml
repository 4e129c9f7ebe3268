# The site's navigation (mkdocs-awesome-nav). A page added under docs/guide/ appears under
# "Guides" by itself (guide/index.md first, then the others by file name); list it explicitly
# here to place it elsewhere.
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Reproduce the paper: tutorials/reproduce.md
      - A first mission: tutorials/first-mission.md
      - Stepping from Python: tutorials/stepping.md
      - Decentralised knowledge: tutorials/decentralised.md
      - Comparing controllers: tutorials/comparing.md
      - Sweeps on a cluster: tutorials/sweeps.md
      - The live page: tutorials/live.md
      - Learning environments: tutorials/learning.md
      - Real places: tutorials/real-places.md
      - Onboard processes: tutorials/onboard.md
      - Writing a plug-in: tutorials/plugin.md
      - Aerial swarms: tutorials/aerial.md
      - Thousands of missions at once: tutorials/batched.md
  - How-to:
      - Tasks, teams and events: how-to/missions.md
      - Vehicles and safety: how-to/vehicles-and-safety.md
      - Editor completion: how-to/editor.md
      - Run directories and outputs: how-to/outputs.md
  - Guides: guide
  - Reference:
      - Mission files: reference/mission.md
      - Sweep files: reference/sweep.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
  - The method: method.md
  - Speed: speed.md
  - Gallery: gallery.md
