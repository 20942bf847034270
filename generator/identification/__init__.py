"""Identification of the plant from bench records: ``records`` reads and cleans a record,
``estimate`` fits a state-space model (N4SID, then least squares for B and D), ``validate``
judges it as the field does, ``experiment`` makes the excitation and runs it on a built-in
plant, ``output`` writes the design-file fragment and the validation page."""
