"""The virtual lab: a simulated rig, its sensors, actuator, table and digital controller,
writing a day of raw logs in the lab's format (docs/raw-format.md) with the truth.

* :mod:`pipeline.lab.rig` - the true rig drawn around the nominal one (structure,
  tendons, actuator, table, analog velocity chain);
* :mod:`pipeline.lab.sensors` - the DAQ channels' signal paths and the devices' timing;
* :mod:`pipeline.lab.trial` - one trial: the table drive, the simulation in phases, the
  topics as written, the truth on the DAQ instants;
* :mod:`pipeline.lab.design` - how the lab designs its controllers (nominal model);
* :mod:`pipeline.lab.schedule` - the day's schedule TOML, read and validated;
* :mod:`pipeline.lab.day` - the day: every trial's file and the ``truth/`` folder
  (its contract: :mod:`pipeline.formats.truth`), and the ``shaketable lab`` command.
"""
