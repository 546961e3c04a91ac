// For the peer drivers: whether a g2o log is 3-D (it has VERTEX_SE3:QUAT or EDGE_SE3 records).
#pragma once

#include <cstdio>
#include <cstring>

inline bool is_3d_g2o(const char* path) {
  FILE* f = std::fopen(path, "r");
  char line[512];
  bool is3d = false;
  while (!is3d && f && std::fgets(line, sizeof line, f))
    is3d = std::strncmp(line, "VERTEX_SE3", 10) == 0 || std::strncmp(line, "EDGE_SE3", 8) == 0;
  if (f) std::fclose(f);
  return is3d;
}
