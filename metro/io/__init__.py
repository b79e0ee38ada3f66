"""Every file format metro reads or writes. Readers name the file and line of every rejection."""
