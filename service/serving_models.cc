// service/serving_models.cc: to come.
