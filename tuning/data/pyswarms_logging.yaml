# Given to pyswarms through LOG_CFG: an incremental logging config that changes
# nothing, so importing pyswarms neither reconfigures the application's logging
# nor writes report.log into the working directory.
version: 1
incremental: true
