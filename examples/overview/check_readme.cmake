# Fails unless README.md contains overview.cpp verbatim as a ```cpp block.
file(READ ${README} readme)
file(READ ${PROGRAM} program)
string(FIND "${readme}" "```cpp\n${program}```" at)
if(at EQUAL -1)
  message(FATAL_ERROR "README.md does not contain ${PROGRAM} verbatim in a ```cpp block: "
                      "copy the file into the README")
endif()
