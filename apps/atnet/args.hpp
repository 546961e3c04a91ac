// A small argument parser: positional arguments, --flags and --options with values.
#pragma once

#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace atnet::cli {

class Args {
 public:
  /// `flags` take no value; `options` take one (--name VALUE or --name=VALUE). May repeat.
  Args(const std::vector<std::string>& argv, std::set<std::string> flags,
       std::set<std::string> options);

  bool ok() const { return error_.empty(); }
  const std::string& error() const { return error_; }
  bool flag(const std::string& name) const { return flags_seen_.count(name) > 0; }
  std::optional<std::string> option(const std::string& name) const;
  std::vector<std::string> all(const std::string& name) const;
  const std::vector<std::string>& positional() const { return positional_; }

  /// Parses an option as a number; sets error() when malformed.
  std::optional<double> number(const std::string& name);
  /// Parses an option as comma-separated numbers (e.g. --sigma 0.1,0.1,0.02); sets error() when
  /// any is malformed or the list is empty.
  std::optional<std::vector<double>> numbers(const std::string& name);

 private:
  std::set<std::string> flags_, options_;
  std::set<std::string> flags_seen_;
  std::multimap<std::string, std::string> values_;
  std::vector<std::string> positional_;
  std::string error_;
};

}  // namespace atnet::cli
