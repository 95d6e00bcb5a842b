"""
The forms data takes between the stages: the table rows and the text inputs.

The row layouts of the blob and vehicle tables that every stage and the ROS
codec share (``tables``), and the reading of YAML and CSV inputs with
one-line errors that name the file (``text_files``).

May import: nothing else in core.
"""
