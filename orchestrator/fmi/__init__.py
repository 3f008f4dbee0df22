"""Everything that speaks FMI: the slave wrapper over FMPy, the vehicle-FMU selection and the SSP export."""
