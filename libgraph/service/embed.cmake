# Writes OUTPUT: a C++ source defining atnet::service::detail::viewer_html() as the text of INPUT.
file(READ "${INPUT}" page)
string(FIND "${page}" ")atnet_page\"" clash)
if(NOT clash EQUAL -1)
  message(FATAL_ERROR "${INPUT} contains the raw string's delimiter")
endif()
file(WRITE "${OUTPUT}.tmp"
  "// Generated from viewer/index.html by embed.cmake: edit that file, not this one.\n"
  "#include \"viewer.hpp\"\n\n"
  "namespace atnet::service::detail {\n\n"
  "const std::string& viewer_html() {\n"
  "  static const std::string page = R\"atnet_page(${page})atnet_page\";\n"
  "  return page;\n"
  "}\n\n"
  "}  // namespace atnet::service::detail\n")
file(COPY_FILE "${OUTPUT}.tmp" "${OUTPUT}" ONLY_IF_DIFFERENT)
