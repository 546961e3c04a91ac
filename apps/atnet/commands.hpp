// The subcommands of atnet; each returns the process exit code.
#pragma once

#include <string>
#include <vector>

namespace atnet::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailed = 1;
inline constexpr int kExitUsage = 2;

int run_chain(const std::vector<std::string>& args);
int run_reduce(const std::vector<std::string>& args);
int run_info(const std::vector<std::string>& args);
int run_solve(const std::vector<std::string>& args);
int run_certify(const std::vector<std::string>& args);
int run_query(const std::vector<std::string>& args);
int run_mc(const std::vector<std::string>& args);
int run_compare(const std::vector<std::string>& args);
int run_plot(const std::vector<std::string>& args);
int run_simulate(const std::vector<std::string>& args);
int run_plan(const std::vector<std::string>& args);
int run_replay(const std::vector<std::string>& args);
int run_serve(const std::vector<std::string>& args);
int run_calibrate(const std::vector<std::string>& args);

}  // namespace atnet::cli
