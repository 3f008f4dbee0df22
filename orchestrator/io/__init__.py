"""Result files: the HDF5 writer and reader (layout, resume check), CSV/MAT export, output locks."""
