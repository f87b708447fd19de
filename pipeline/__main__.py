"""``python -m pipeline`` is the ``shaketable`` command."""

from pipeline.cli import command

command()
